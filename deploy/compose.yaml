# The API plus simulated vehicles:  docker compose -f deploy/compose.yaml --env-file deploy/.env up
#
# The service listens on 0.0.0.0 inside its container, so it refuses to start until an API key
# exists; create one first (it is printed once, keep it):
#   docker compose -f deploy/compose.yaml run --rm api gcqap-mission keys create --role admin
#
# The vehicles listen on 127.0.0.1 (loopback only, like the tests), so the simulator shares the
# API container's network namespace; register vehicle i with
#   POST /v1/vehicles {"name": "sim-I", "url": "udpout:127.0.0.1:BASE+i", "system_id": i + 1}
#
# PostgreSQL instead of SQLite: the "postgres" profile, with the service pointed at it:
#   GCQAP_DATABASE_URL=postgresql+psycopg://gcqap:gcqap@postgres:5432/gcqap \
#     docker compose -f deploy/compose.yaml --profile postgres up
services:
  api:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: gcqap-mission:latest
    env_file: .env
    environment:
      GCQAP_DATABASE_URL: ${GCQAP_DATABASE_URL:-sqlite:////data/gcqap.db}
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - gcqap-data:/data
    stop_signal: SIGTERM
    stop_grace_period: 15s
    restart: unless-stopped

  sim:
    image: gcqap-mission:latest
    depends_on:
      - api
    network_mode: "service:api"
    env_file: .env
    command:
      - sh
      - -c
      - >-
        exec python -m sim_vehicle
        --vehicles "$${GCQAP_SIM_VEHICLES:-3}"
        --base-port "$${GCQAP_SIM_BASE_PORT:-14540}"
        --speedup "$${GCQAP_SIM_SPEEDUP:-1}"
    stop_signal: SIGINT
    restart: unless-stopped

  postgres:
    profiles: ["postgres"]
    image: postgres:16
    environment:
      POSTGRES_USER: gcqap
      POSTGRES_PASSWORD: gcqap
      POSTGRES_DB: gcqap
    volumes:
      - gcqap-pg:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U gcqap -d gcqap"]
      interval: 5s
      retries: 10
    restart: unless-stopped

volumes:
  gcqap-data:
  gcqap-pg:
