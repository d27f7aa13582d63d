# systemd/: the unit, udev, sysctl.d and configuration files for a robot PC.
# `cmake --install BUILD` (or `--component systemd` for these alone) puts:
#   combwatchd.service            -> <prefix>/lib/systemd/system
#   60-combwatch-*.rules          -> <prefix>/lib/udev/rules.d
#   60-combwatch-gige.conf        -> <prefix>/lib/sysctl.d
#   combwatchd.toml               -> /etc/combwatch (ConfigurationDirectory=; kept if it exists)
#   combwatchd.toml.example       -> /etc/combwatch (always the current example)
#   docs/daemon.md                -> <docdir> (the unit's Documentation=)
# The unit runs DynamicUser=yes, so there is no sysusers.d entry. The
# configuration directory is absolute on purpose: the unit reads
# /etc/combwatch whatever the prefix; DESTDIR still applies (staged installs).
include(GNUInstallDirs)
set(COMBWATCH_CONFIG_DIR "/etc/combwatch" CACHE PATH "Where combwatchd.toml is installed (the unit reads it there)")
set(COMBWATCH_DOC_DIR "${CMAKE_INSTALL_FULL_DOCDIR}")

configure_file(combwatchd.service.in ${CMAKE_BINARY_DIR}/systemd/combwatchd.service @ONLY)

install(FILES ${CMAKE_BINARY_DIR}/systemd/combwatchd.service
        DESTINATION lib/systemd/system COMPONENT systemd)
install(FILES 60-combwatch-usb3vision.rules 60-combwatch-gpio.rules
        DESTINATION lib/udev/rules.d COMPONENT systemd)
install(FILES 60-combwatch-gige.conf DESTINATION lib/sysctl.d COMPONENT systemd)
install(FILES combwatchd.toml DESTINATION ${COMBWATCH_CONFIG_DIR} RENAME combwatchd.toml.example COMPONENT systemd)
# An operator's edited configuration is never overwritten.
install(CODE "
  set(_cfg \"\$ENV{DESTDIR}${COMBWATCH_CONFIG_DIR}/combwatchd.toml\")
  if(EXISTS \"\${_cfg}\")
    message(STATUS \"Keeping existing: \${_cfg}\")
  else()
    # file(INSTALL) prepends DESTDIR to an absolute destination itself.
    file(INSTALL \"${CMAKE_CURRENT_SOURCE_DIR}/combwatchd.toml\" DESTINATION \"${COMBWATCH_CONFIG_DIR}\")
  endif()" COMPONENT systemd)
install(FILES ${CMAKE_SOURCE_DIR}/docs/daemon.md DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT systemd)
