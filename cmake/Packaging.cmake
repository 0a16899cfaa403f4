# Install rules and the Debian package (CPack DEB): `cpack -G DEB` in the build directory makes
# rubi_<version>_<arch>.deb with rubid, rubictl and rubi-dashboard in /usr/bin, the default
# configuration /etc/rubi/rubid.yaml (a conffile), the systemd unit rubid.service, and maintainer
# scripts that create the `rubi` system user (deploy/debian/). The package ships no downloaded
# weights: /usr/share/rubi/fetch-face-models fetches the face-api ones after installing
# (docs/deployment.md, "Debian package"). tests/deploy/test_deb_package.py checks the result.
set(RUBI_DEB_DIR "${PROJECT_SOURCE_DIR}/deploy/debian")
# `cpack` / `make install` package what is built and do not rebuild `all` first (the build
# directory is built by scripts/build.sh; a package step must not start a compile of its own).
set(CMAKE_SKIP_INSTALL_ALL_DEPENDENCY ON)

foreach(tool rubid rubictl rubi-dashboard)
  if(TARGET ${tool})
    install(TARGETS ${tool} RUNTIME DESTINATION bin COMPONENT rubi)
  endif()
endforeach()
# Files outside the /usr prefix are absolute: the package owns them at exactly these paths.
install(FILES "${RUBI_DEB_DIR}/rubid.yaml" DESTINATION /etc/rubi COMPONENT rubi)
install(FILES "${PROJECT_SOURCE_DIR}/deploy/systemd/rubid.service"
        DESTINATION /lib/systemd/system COMPONENT rubi)
install(PROGRAMS "${RUBI_DEB_DIR}/fetch-face-models" DESTINATION share/rubi COMPONENT rubi)
install(PROGRAMS "${PROJECT_SOURCE_DIR}/scripts/fetch-face-models.sh"
        DESTINATION share/rubi/scripts COMPONENT rubi)
install(FILES "${PROJECT_SOURCE_DIR}/docs/deployment.md" "${PROJECT_SOURCE_DIR}/docs/configuration.md"
        DESTINATION share/doc/rubi COMPONENT rubi)
install(FILES "${PROJECT_SOURCE_DIR}/server/rubid.example.yaml"
        DESTINATION share/doc/rubi/examples COMPONENT rubi)

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME rubi)
set(CPACK_PACKAGE_VENDOR "rubi")
set(CPACK_PACKAGE_CONTACT "rubi maintainers <rubi@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "perception daemon (gRPC) for classroom social robots")
set(CPACK_PACKAGE_DESCRIPTION
    "rubid answers a classroom robot's questions over gRPC: faces (who, landmarks, expressions),\
 classroom analytics and active object recognition. Also rubictl (command line) and\
 rubi-dashboard (the teachers' web page).")
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
# Shared-library dependencies come from dpkg-shlibdeps; these are the rest: adduser for the
# postinst, opencv-data for the Haar face detector's cascade.
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser, opencv-data")
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "npm, postgresql-15")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    "${RUBI_DEB_DIR}/conffiles;${RUBI_DEB_DIR}/postinst;${RUBI_DEB_DIR}/prerm;${RUBI_DEB_DIR}/postrm")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
set(CPACK_INSTALL_CMAKE_PROJECTS "${CMAKE_BINARY_DIR};${PROJECT_NAME};rubi;/")
include(CPack)
