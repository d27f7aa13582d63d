# combwatch_slurm: the Slurm backend of the mapping job (spool, sbatch, squeue/scontrol).
add_library(combwatch_slurm STATIC slurm_map.cc)
target_link_libraries(combwatch_slurm PUBLIC combwatch_core nlohmann_json::nlohmann_json)
