# The gcqap-mission REST API (and, with another command, the simulated vehicles).
#   docker build -f deploy/Dockerfile -t gcqap-mission .
#   docker run --rm -v gcqap-data:/data gcqap-mission gcqap-mission keys create --role admin
#   docker run -p 127.0.0.1:8000:8000 -v gcqap-data:/data gcqap-mission
# The service listens on 0.0.0.0 inside the container, so it refuses to start until a key exists.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    GCQAP_DATABASE_URL=sqlite:////data/gcqap.db \
    GCQAP_DATA_DIR=/data

WORKDIR /app
COPY pyproject.toml README.md ./
COPY gcqap_mission ./gcqap_mission
COPY sim_vehicle ./sim_vehicle
COPY api ./api
RUN pip install ".[postgres]" \
    && useradd --create-home --uid 1000 gcqap \
    && mkdir -p /data \
    && chown gcqap /data

USER gcqap
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=3s --retries=3 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/v1/health', timeout=2)"
CMD ["gcqap-mission", "serve", "--host", "0.0.0.0", "--port", "8000"]
