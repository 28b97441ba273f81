# The campaign service on a dask cluster: one api (uvicorn), one dask scheduler (dashboard on
# port 8787) and N workers, all from the same image.
#
#   GSC_API_KEYS='a-long-random-key' docker compose up --build --scale worker=8
#
# SQLite and the Parquet results live in the named volume gsc-data (mounted at /data in the
# api, the only process that reads or writes them: the workers get their inputs from the
# scheduler). Run a single api: it owns the campaign runner.
services:
  scheduler:
    build: .
    image: gsc-tuner:latest
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    ports:
      - "8787:8787"
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://localhost:8787/health', timeout=5)"]
      interval: 10s
      timeout: 6s
      retries: 6
      start_period: 10s
    restart: unless-stopped

  worker:
    image: gsc-tuner:latest
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1",
              "--dashboard-address", ":8788", "--memory-limit", "${GSC_WORKER_MEMORY:-4GiB}"]
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://localhost:8788/health', timeout=5)"]
      interval: 15s
      timeout: 6s
      retries: 4
      start_period: 20s
    restart: unless-stopped

  api:
    image: gsc-tuner:latest
    command: ["uvicorn", "--factory", "service.api.app:create_app", "--host", "0.0.0.0",
              "--port", "8000"]
    environment:
      GSC_SCHEDULER: tcp://scheduler:8786
      GSC_DATA_DIR: /data
      GSC_API_KEYS: ${GSC_API_KEYS:-}
      GSC_OPEN_READS: ${GSC_OPEN_READS:-false}
      GSC_MAX_CONCURRENT: ${GSC_MAX_CONCURRENT:-2}
    volumes:
      - gsc-data:/data
    ports:
      - "8000:8000"
    depends_on:
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://localhost:8000/api/v1/health', timeout=5)"]
      interval: 15s
      timeout: 8s
      retries: 4
      start_period: 20s
    restart: unless-stopped

volumes:
  gsc-data:
