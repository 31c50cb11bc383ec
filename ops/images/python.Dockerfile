# Stands in for python:3.11-slim-bookworm where no registry is reachable: Debian's Python 3.11
# in a venv first on PATH (python, pip), on the debootstrap base image.
ARG BASE_IMAGE=bodyatlas-local/debian:bookworm
FROM ${BASE_IMAGE}
RUN apt-get update && apt-get install -y --no-install-recommends python3 python3-venv ca-certificates \
 && rm -rf /var/lib/apt/lists/* && python3 -m venv /opt/python
ENV PATH=/opt/python/bin:$PATH
