# One image for the campaign service's api, the dask scheduler and the dask workers, so that
# every process runs the same code and library versions (see docker-compose.yml).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    GSC_DATA_DIR=/data \
    MPLBACKEND=Agg

WORKDIR /src
COPY pyproject.toml README.md ./
COPY simcore simcore
COPY campaigns campaigns
COPY storage storage
COPY service service
# the second and third lines compile the Newton kernel (simcore/compiled.py) into numba's
# cache, for GSC converters and for two-axis machines with the paper's controls (each
# combination of model kinds is its own specialisation, compiled on first use otherwise)
RUN pip install . \
    && gsc simulate --no-event --t-end 0.5 --json > /dev/null \
    && gsc simulate --generators two-axis --exciter dc1 --governor tg1 --pss pss2 --no-event \
       --t-end 0.5 --json > /dev/null \
    && useradd --create-home --uid 10001 gsc \
    && mkdir -p /data \
    && chown gsc /data

USER gsc
WORKDIR /home/gsc
VOLUME ["/data"]
# 8000: REST API; 8786: dask scheduler; 8787: dask dashboard
EXPOSE 8000 8786 8787
CMD ["gsc", "serve", "--host", "0.0.0.0", "--port", "8000"]
