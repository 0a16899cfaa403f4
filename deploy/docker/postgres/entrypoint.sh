#!/bin/sh
# First start: initdb with the superuser `rubi` (password from $POSTGRES_PASSWORD_FILE, scram),
# database `rubi`, password logins from any address of the compose network; then PostgreSQL.
set -eu
bin=/usr/lib/postgresql/15/bin
if [ ! -r "$POSTGRES_PASSWORD_FILE" ] || [ -d "$POSTGRES_PASSWORD_FILE" ]; then
  echo "rubi-postgres: cannot read the password file $POSTGRES_PASSWORD_FILE (POSTGRES_PASSWORD_FILE; compose.yaml mounts \${RUBI_SECRETS}/pg-password)" >&2
  exit 1
fi
if [ ! -s "$PGDATA/PG_VERSION" ]; then
  pw=$(mktemp)
  head -n1 "$POSTGRES_PASSWORD_FILE" > "$pw"
  "$bin/initdb" -D "$PGDATA" -U rubi --pwfile="$pw" --auth-local=scram-sha-256 \
    --auth-host=scram-sha-256 --encoding=UTF8 > /dev/null
  rm -f "$pw"
  printf 'host all all 0.0.0.0/0 scram-sha-256\nhost all all ::/0 scram-sha-256\n' >> "$PGDATA/pg_hba.conf"
  echo "CREATE DATABASE rubi OWNER rubi;" | "$bin/postgres" --single -D "$PGDATA" postgres > /dev/null
  echo "rubi-postgres: initialised $PGDATA (database rubi, owner rubi)"
fi
exec "$bin/postgres" -D "$PGDATA" -c listen_addresses='*' -c unix_socket_directories=/tmp
