# Deployment tests (label deploy; docs/deployment.md): the Debian package and its systemd unit
# on the host (test_deb_package.py, ~10 s), and the containers (test_containers.py: dockerd
# started by the test, base images from debootstrap, the rubid image, the .deb in a fresh
# Debian, compose with PostgreSQL and Prometheus). Both exit 77 (skipped) when their tools are
# missing. They package what the build made (cpack does not rebuild), so they need rubid,
# rubictl and rubi-dashboard built.
set(RUBI_DEPLOY_ENV "RUBI_REPO=${PROJECT_SOURCE_DIR};RUBI_BUILD=${PROJECT_BINARY_DIR}")
add_test(NAME deploy.deb_package COMMAND /usr/bin/python3
  ${CMAKE_CURRENT_SOURCE_DIR}/test_deb_package.py)
set_tests_properties(deploy.deb_package PROPERTIES LABELS deploy TIMEOUT 300
  SKIP_RETURN_CODE 77 ENVIRONMENT "${RUBI_DEPLOY_ENV}")
# Measured on 2 cores: ~5-7 minutes from a cold start (debootstrap ~1 min, image builds with
# apt installs ~3 min, the .deb in debian:12 ~1 min, compose ~1 min).
add_test(NAME deploy.containers COMMAND /usr/bin/python3
  ${CMAKE_CURRENT_SOURCE_DIR}/test_containers.py)
set_tests_properties(deploy.containers PROPERTIES LABELS deploy TIMEOUT 1500
  SKIP_RETURN_CODE 77 ENVIRONMENT "${RUBI_DEPLOY_ENV}")
