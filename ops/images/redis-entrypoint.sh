#!/bin/sh
# As the official image: a redis-server started without a config file listens on every address of the
# container's network (protected mode off), the network being the compose project's own.
if [ "${1:-}" = "redis-server" ] && [ "${2:-}" != "/etc/redis/redis.conf" ]; then
  set -- "$@" --protected-mode no --bind "*"
fi
exec "$@"
