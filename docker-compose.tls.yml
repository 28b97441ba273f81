# Optional override: dask with TLS and mutual authentication between the api, the scheduler and
# the workers (without it the scheduler accepts any client that reaches port 8786).
#
#   docker compose -f docker-compose.yml -f docker-compose.tls.yml up --build --scale worker=8
#
# Put in ./certs (mounted read-only at /certs): ca.pem (the CA that signed the others) and
# one certificate and key each for the scheduler, the workers and the client (the api),
# e.g. made with openssl (docs/service.md, "Securing the dask cluster"). Every component
# refuses plain tcp:// connections (require-encryption) and a peer whose certificate the CA
# did not sign.
x-dask-tls: &dask-tls
  DASK_DISTRIBUTED__COMM__REQUIRE_ENCRYPTION: "True"
  DASK_DISTRIBUTED__COMM__TLS__CA_FILE: /certs/ca.pem
  DASK_DISTRIBUTED__COMM__TLS__SCHEDULER__CERT: /certs/scheduler.pem
  DASK_DISTRIBUTED__COMM__TLS__SCHEDULER__KEY: /certs/scheduler-key.pem
  DASK_DISTRIBUTED__COMM__TLS__WORKER__CERT: /certs/worker.pem
  DASK_DISTRIBUTED__COMM__TLS__WORKER__KEY: /certs/worker-key.pem
  DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT: /certs/client.pem
  DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY: /certs/client-key.pem

services:
  scheduler:
    command: ["dask", "scheduler", "--protocol", "tls", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    environment: *dask-tls
    volumes:
      - ./certs:/certs:ro

  worker:
    command: ["dask", "worker", "tls://scheduler:8786", "--nworkers", "1", "--nthreads", "1",
              "--dashboard-address", ":8788", "--memory-limit", "${GSC_WORKER_MEMORY:-4GiB}"]
    environment: *dask-tls
    volumes:
      - ./certs:/certs:ro

  api:
    environment:
      <<: *dask-tls
      GSC_SCHEDULER: tls://scheduler:8786
    volumes:
      - ./certs:/certs:ro
