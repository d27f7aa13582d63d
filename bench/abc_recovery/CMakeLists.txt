# abc_recovery: the bee-colony recovery of lost inter-row pairs against the
# plain KLT on simulated scans (docs/abc.md). Run by hand, never as a test.
add_executable(abc_recovery abc_recovery.cc)
target_link_libraries(abc_recovery PRIVATE combwatch_sim combwatch_core CLI11::CLI11)
