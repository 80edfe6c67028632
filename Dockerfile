# ScanHD service image: CPU PyTorch, non-root, data dir as a volume, the default model baked in.
#
#   docker build -t scanhd .
#   docker run -p 127.0.0.1:8000:8000 -v scanhd-data:/data scanhd
#
# The build trains the default world's model (`scanhd bake`, the first start's own training), so
# a first start only migrates the database, imports that model and the world and serves within
# seconds. SCANHD_TRAIN_ON_START=1 trains at first start instead (a plant's own data with
# SCANHD_FIRST_START_DATA needs no switch: the baked model is only for the generated world).
#
# To bake a CLIP checkpoint in, put the weights file into docker/clip/ and build with
#   --build-arg ENCODER=clip --build-arg CLIP_CHECKPOINT=<file name> [--build-arg CLIP_MODEL=ViT-B-32]
# The entrypoint is `scanhd`; the default command `serve` is the same code path as `make serve`
# (`docker run scanhd worker` runs the flywheel worker).

ARG PYTHON_IMAGE=python:3.11-slim-bookworm

FROM ${PYTHON_IMAGE} AS build
ARG ENCODER=lite
# torch (and torchvision, for clip only) come from this index alone (pip --index-url: no PyPI to
# fall back to, whose Linux torch wheels are CUDA builds of several GB); the versions must
# satisfy pyproject. Their own dependencies (filelock, sympy, ...) come from PyPI with the
# project's.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ARG TORCH_VERSION=2.14.1
ARG TORCHVISION_VERSION=0.29.1
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
RUN pip install --no-deps --index-url "${TORCH_INDEX_URL}" "torch==${TORCH_VERSION}" \
    && if [ "${ENCODER}" = clip ]; then pip install --no-deps --index-url "${TORCH_INDEX_URL}" \
        "torchvision==${TORCHVISION_VERSION}"; fi
WORKDIR /src
# Every other package from the lock, with its hash (requirements/, made by `make lock`; torch
# and torchvision are left out of it, taken above from the CPU index); then the project itself,
# built with the lock's setuptools.
COPY requirements/service.lock requirements/service-clip.lock requirements/
RUN lock=requirements/service.lock; if [ "${ENCODER}" = clip ]; then lock=requirements/service-clip.lock; fi \
    && pip install --require-hashes -r "$lock"
COPY pyproject.toml README.md ./
COPY scanhd scanhd
COPY flywheel flywheel
COPY app app
COPY migrations migrations
COPY benchmarks benchmarks
RUN pip install --no-deps --no-build-isolation . && pip check
COPY docker/check_cpu_build.py /usr/local/bin/check_cpu_build.py
# After the project's own install, so that a dependency that pulled a CUDA build fails too.
RUN python /usr/local/bin/check_cpu_build.py

FROM build AS bake
ARG ENCODER=lite
ARG CLIP_MODEL=
ARG CLIP_CHECKPOINT=
COPY docker/clip/ /opt/scanhd/clip/
ENV HF_HUB_OFFLINE=1 \
    TRANSFORMERS_OFFLINE=1 \
    SCANHD_ENCODER=${ENCODER} \
    SCANHD_CLIP_MODEL=${CLIP_MODEL} \
    SCANHD_CLIP_CHECKPOINT=${CLIP_CHECKPOINT:+/opt/scanhd/clip/}${CLIP_CHECKPOINT}
RUN scanhd bake --out /opt/scanhd/first-start --quiet
# Written as root with private temporary files' modes; the service's user reads them.
RUN chmod -R a+rX /opt/scanhd/first-start

FROM ${PYTHON_IMAGE} AS runtime
ARG ENCODER=lite
ARG CLIP_MODEL=
ARG CLIP_CHECKPOINT=
RUN useradd --system --uid 10001 --create-home --home-dir /home/scanhd scanhd \
    && mkdir -p /data /opt/scanhd/clip && chown scanhd:scanhd /data
COPY --from=build /opt/venv /opt/venv
COPY docker/clip/ /opt/scanhd/clip/
COPY --from=bake /opt/scanhd/first-start /opt/scanhd/first-start
ENV PATH=/opt/venv/bin:$PATH \
    HF_HUB_OFFLINE=1 \
    TRANSFORMERS_OFFLINE=1 \
    SCANHD_DATA_DIR=/data \
    SCANHD_HOST=0.0.0.0 \
    SCANHD_PORT=8000 \
    SCANHD_FIRST_START_BUNDLE=/opt/scanhd/first-start \
    SCANHD_ENCODER=${ENCODER} \
    SCANHD_CLIP_MODEL=${CLIP_MODEL} \
    SCANHD_CLIP_CHECKPOINT=${CLIP_CHECKPOINT:+/opt/scanhd/clip/}${CLIP_CHECKPOINT}
USER scanhd
VOLUME ["/data"]
EXPOSE 8000
# /readyz on SCANHD_HOST:SCANHD_PORT as the container sets them (`scanhd healthcheck`'s probe,
# without the command line's imports, which can outlast the timeout on a busy machine).
# The long start period covers a first start that trains (SCANHD_TRAIN_ON_START=1); a success
# ends it, so a baked start reports healthy at the first probe after it is ready.
HEALTHCHECK --interval=10s --timeout=5s --start-period=20m --retries=3 \
    CMD ["python", "-m", "app.healthcheck"]
ENTRYPOINT ["scanhd"]
CMD ["serve"]
