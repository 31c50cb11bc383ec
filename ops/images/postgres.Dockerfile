# Stands in for postgres:16-alpine in ops/compose.test.yml: Debian's PostgreSQL 15 on the base image,
# initialised from POSTGRES_USER/POSTGRES_PASSWORD/POSTGRES_DB on an empty data volume.
ARG BASE_IMAGE=bodyatlas-local/debian:bookworm
FROM ${BASE_IMAGE}
RUN apt-get update && apt-get install -y --no-install-recommends postgresql-15 && rm -rf /var/lib/apt/lists/* \
 && mkdir -p /var/lib/postgresql/data /run/postgresql && chown -R postgres:postgres /var/lib/postgresql /run/postgresql
ENV PATH=/usr/lib/postgresql/15/bin:$PATH PGDATA=/var/lib/postgresql/data
COPY postgres-entrypoint.sh /usr/local/bin/postgres-entrypoint.sh
USER postgres
CMD ["postgres-entrypoint.sh"]
