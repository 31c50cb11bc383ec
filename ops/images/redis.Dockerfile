# Stands in for redis:7-alpine in ops/compose.test.yml: Debian's redis-server (7.0) on the base image.
ARG BASE_IMAGE=bodyatlas-local/debian:bookworm
FROM ${BASE_IMAGE}
RUN apt-get update && apt-get install -y --no-install-recommends redis-server && rm -rf /var/lib/apt/lists/* \
 && mkdir -p /data && chown redis:redis /data
COPY redis-entrypoint.sh /usr/local/bin/redis-entrypoint.sh
USER redis
WORKDIR /data
ENTRYPOINT ["redis-entrypoint.sh"]
CMD ["redis-server", "--appendonly", "yes"]
