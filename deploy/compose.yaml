# The API plus simulated vehicles:  docker compose -f deploy/compose.yaml --env-file deploy/.env up
#
# The vehicles listen on 127.0.0.1 (loopback only, like the tests), so the simulator shares the
# API container's network namespace: the API reaches vehicle i at udpout:127.0.0.1:BASE+i.
# Register them with POST /v1/vehicles (url udpout:127.0.0.1:BASE+i, system id i + 1).
services:
  api:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: gcqap-mission:latest
    env_file: .env
    environment:
      GCQAP_DATABASE_URL: sqlite:////data/gcqap.db
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - gcqap-data:/data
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

volumes:
  gcqap-data:
