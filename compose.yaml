# A plant server: the ScanHD service on PostgreSQL.
#   POSTGRES_PASSWORD=... docker compose up -d
#   docker compose logs scanhd | grep "admin API key"    # printed once, on the first start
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

  scanhd:
    build: .
    depends_on:
      db:
        condition: service_healthy
    environment:
      SCANHD_DATABASE_URL: postgresql+psycopg://scanhd:${POSTGRES_PASSWORD}@db:5432/scanhd
      SCANHD_WORKERS: ${SCANHD_WORKERS:-2}
    ports:
      # Published on the host's loopback only; put a TLS proxy in front for the cell network.
      - "127.0.0.1:8000:8000"
    volumes:
      - scanhd-data:/data
    restart: unless-stopped

volumes:
  db-data:
  scanhd-data:
