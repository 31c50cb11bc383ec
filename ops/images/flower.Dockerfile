# Stands in for mher/flower:2.0 in ops/compose.test.yml: Flower 2.0.1 with the lock's Celery and
# Redis client, on the local Python image (pip through the ca_bundle secret, as the app image).
ARG PYTHON_IMAGE=bodyatlas-local/python:3.11-bookworm
FROM ${PYTHON_IMAGE}
RUN --mount=type=secret,id=ca_bundle \
    if [ -s /run/secrets/ca_bundle ]; then export PIP_CERT=/run/secrets/ca_bundle; fi \
 && pip install --no-cache-dir flower==2.0.1 celery==5.7.0 kombu==5.7.0 redis==8.2.0 packaging==26.3 \
 && useradd --system --create-home flower
USER flower
