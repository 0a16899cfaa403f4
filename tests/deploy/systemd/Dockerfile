# A systemd-booted Debian 12 for test_containers.py: the rubi .deb is installed into it with
# systemd running as PID 1, so its postinst enables and starts rubid.service with the unit's
# full sandboxing, and `systemctl status rubid` is read for real. Test-only: runs with every capability and no seccomp profile.
FROM debian:12
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends systemd systemd-sysv \
    && rm -rf /var/lib/apt/lists/* \
    && systemctl mask getty.target console-getty.service systemd-logind.service \
       systemd-udevd.service systemd-udev-trigger.service systemd-networkd.service
STOPSIGNAL SIGRTMIN+3
CMD ["/lib/systemd/systemd"]
