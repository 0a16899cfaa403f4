# PostgreSQL 15 for rubid's store (compose.yaml), from Debian's package on debian:12 (made by
# build-images.sh from a Debian bootstrap; no registry image). The database `rubi` and its owner
# `rubi` are created on the first start, with the password read from the file
# POSTGRES_PASSWORD_FILE (compose mounts it; the same file rubid reads).
FROM debian:12
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends postgresql-15 \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /var/lib/rubi-postgres && chown postgres:postgres /var/lib/rubi-postgres
COPY entrypoint.sh /usr/local/bin/rubi-postgres
ENV PGDATA=/var/lib/rubi-postgres/data POSTGRES_PASSWORD_FILE=/run/secrets/pg-password
USER postgres
VOLUME ["/var/lib/rubi-postgres"]
EXPOSE 5432
# healthy once it accepts connections (compose starts rubid after that)
HEALTHCHECK --interval=2s --timeout=3s --retries=60 CMD ["/usr/lib/postgresql/15/bin/pg_isready", "-q", "-h", "127.0.0.1", "-p", "5432"]
ENTRYPOINT ["/usr/local/bin/rubi-postgres"]
