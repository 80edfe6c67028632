# ScanHD service image: CPU PyTorch, non-root, data dir as a volume.
#
#   docker build -t scanhd .
#   docker run -p 127.0.0.1:8000:8000 -v scanhd-data:/data scanhd
#
# To bake a CLIP checkpoint in, put the weights file into docker/clip/ and build with
#   --build-arg ENCODER=clip --build-arg CLIP_CHECKPOINT=<file name> [--build-arg CLIP_MODEL=ViT-B-32]
# The entrypoint is `scanhd serve`, the same code path as `make serve`.

ARG PYTHON_IMAGE=python:3.11-slim-bookworm

FROM ${PYTHON_IMAGE} AS build
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH
# CPU-only wheels first, so the project's pins resolve to them instead of the CUDA builds.
RUN pip install --index-url "${TORCH_INDEX_URL}" torch==2.14.1 torchvision==0.29.1
WORKDIR /src
COPY pyproject.toml README.md ./
COPY scanhd scanhd
COPY flywheel flywheel
COPY app app
COPY migrations migrations
COPY benchmarks benchmarks
RUN pip install .

FROM ${PYTHON_IMAGE} AS runtime
ARG ENCODER=lite
ARG CLIP_MODEL=
ARG CLIP_CHECKPOINT=
RUN useradd --system --uid 10001 --create-home --home-dir /home/scanhd scanhd \
    && mkdir -p /data /opt/scanhd/clip && chown scanhd:scanhd /data
COPY --from=build /opt/venv /opt/venv
COPY docker/clip/ /opt/scanhd/clip/
ENV PATH=/opt/venv/bin:$PATH \
    HF_HUB_OFFLINE=1 \
    TRANSFORMERS_OFFLINE=1 \
    SCANHD_DATA_DIR=/data \
    SCANHD_HOST=0.0.0.0 \
    SCANHD_PORT=8000 \
    SCANHD_ENCODER=${ENCODER} \
    SCANHD_CLIP_MODEL=${CLIP_MODEL} \
    SCANHD_CLIP_CHECKPOINT=${CLIP_CHECKPOINT:+/opt/scanhd/clip/}${CLIP_CHECKPOINT}
USER scanhd
VOLUME ["/data"]
EXPOSE 8000
# The first start trains the default model (a few minutes), hence the long start period.
HEALTHCHECK --interval=30s --timeout=5s --start-period=15m --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
ENTRYPOINT ["scanhd", "serve"]
