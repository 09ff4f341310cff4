# Example Snakemake profile for Slurm (snakemake >= 8 with snakemake-executor-plugin-slurm):
#   pip install snakemake snakemake-executor-plugin-slurm
#   snakemake -s workflow/Snakefile --configfile workflow/config.yaml --profile workflow/profiles/slurm
# Replace the account and partition with your cluster's. Every fit job asks for one CPU
# (the Snakefile sets RAYON_NUM_THREADS to the job's threads).
executor: slurm
jobs: 200                   # jobs queued at once
latency-wait: 60            # shared file systems may show outputs late
retries: 1                  # resubmit a failed job once (e.g. preempted)
rerun-incomplete: true
printshellcmds: true
default-resources:
  slurm_account: "my_account"
  slurm_partition: "cpu"
  runtime: 30               # minutes per fit
  mem_mb: 4000
  cpus_per_task: 1
set-resources:
  summary:
    runtime: 10
    mem_mb: 1000
