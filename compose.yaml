# A plant server: two API replicas behind nginx, one flywheel worker, PostgreSQL.
#   POSTGRES_PASSWORD=... docker compose up -d
#   docker compose logs setup | grep "admin API key"    # printed once, on the first start
# The password goes to libpq as PGPASSWORD, never into a URL, so any character is safe in it.
# Photos are kept in the database (the default on PostgreSQL), so the replicas share them.

x-scanhd: &scanhd
  image: scanhd:local # built once, run by every ScanHD service
  build: .
  environment: &scanhd-environment
    SCANHD_DATABASE_URL: postgresql+psycopg://scanhd@db:5432/scanhd
    PGPASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
  restart: unless-stopped

services:
  db:
    image: postgres:16-bookworm
    environment:
      POSTGRES_USER: scanhd
      POSTGRES_DB: scanhd
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - db-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U scanhd -d scanhd"]
      interval: 5s
      timeout: 3s
      retries: 20
    restart: unless-stopped

  # The first start, once: migrate, import the baked model, create the admin key; then exit.
  setup:
    <<: *scanhd
    command: ["prepare", "--quiet"]
    depends_on:
      db:
        condition: service_healthy
    restart: on-failure

  api-1: &api
    <<: *scanhd
    environment:
      <<: *scanhd-environment
      SCANHD_RUN_WORKER: "false"
      SCANHD_WORKERS: ${SCANHD_WORKERS:-2}
    depends_on:
      setup:
        condition: service_completed_successfully
    volumes:
      - api-1-data:/data

  api-2:
    <<: *api
    volumes:
      - api-2-data:/data

  worker:
    <<: *scanhd
    command: ["worker"]
    depends_on:
      setup:
        condition: service_completed_successfully
    volumes:
      - worker-data:/data
    healthcheck:
      disable: true # it serves no /readyz

  nginx:
    image: nginx:stable-bookworm
    depends_on:
      - api-1
      - api-2
    volumes:
      - ./docker/nginx.conf:/etc/nginx/conf.d/default.conf:ro
    ports:
      # Published on the host's loopback only; put TLS in front for the cell network.
      - "127.0.0.1:8000:8000"
    restart: unless-stopped

volumes:
  db-data:
  api-1-data:
  api-2-data:
  worker-data:
