# The daemon's scan lifecycle: sessions, the loops, the mapping worker.
add_library(combwatch_lifecycle STATIC scan_session.cc daemon.cc acquisition.cc recorder.cc finisher.cc
            mapping_worker.cc slurm_mapping_worker.cc report_pages.cc)
target_link_libraries(combwatch_lifecycle PUBLIC combwatch_diagnostics combwatch_drivers combwatch_metrics
                      combwatch_history combwatch_config combwatch_log combwatch_systemd combwatch_slurm
                      combwatch_http)
