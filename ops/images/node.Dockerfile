# Stands in for node:20-bookworm-slim: the host's Node 20 (nodesource build, node, npm and npx with
# /usr/lib/node_modules, packed as nodejs.tar by ops/compose_test.sh) on the debootstrap base image.
ARG BASE_IMAGE=bodyatlas-local/debian:bookworm
FROM ${BASE_IMAGE}
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates && rm -rf /var/lib/apt/lists/*
ADD nodejs.tar /
