# The stack on a machine that reaches no image registry (ops/compose_test.sh):
#   docker-compose -f docker-compose.yml -f ops/compose.test.yml up -d --no-build
# Redis, PostgreSQL and Flower are built from Debian packages on a debootstrap base image
# (ops/images/); the API and workers are the repository's Dockerfile built on the local Python image.
# The production file keeps the official images.
services:
  api:
    build:
      context: .
      args:
        PYTHON_IMAGE: bodyatlas-local/python:3.11-bookworm
        NODE_IMAGE: bodyatlas-local/node:20-bookworm
    environment:
      # Short enough that a killed worker's fit is redelivered while the test waits (Redis: unacked
      # messages come back after the visibility timeout).
      BODYATLAS_VISIBILITY_TIMEOUT: "${BODYATLAS_VISIBILITY_TIMEOUT:-120}"
  worker:
    environment:
      BODYATLAS_VISIBILITY_TIMEOUT: "${BODYATLAS_VISIBILITY_TIMEOUT:-120}"
  worker-light:
    environment:
      BODYATLAS_VISIBILITY_TIMEOUT: "${BODYATLAS_VISIBILITY_TIMEOUT:-120}"
  redis:
    image: bodyatlas-local/redis:7
    build: { context: ops/images, dockerfile: redis.Dockerfile }
  postgres:
    image: bodyatlas-local/postgres:15
    build: { context: ops/images, dockerfile: postgres.Dockerfile }
  flower:
    image: bodyatlas-local/flower:2.0.1
    build: { context: ops/images, dockerfile: flower.Dockerfile }
