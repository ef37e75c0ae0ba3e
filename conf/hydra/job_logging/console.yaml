# Hydra's default job logging without its file handler: the entry points start the log
# file (<output dir>/<job name>.log) themselves once the run is accepted
# (torchrl_warmstart/infra/run_dirs.py accept_output_dir), so a refused command writes nothing
# into an existing run directory.
version: 1
formatters:
  simple:
    format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
handlers:
  console:
    class: logging.StreamHandler
    formatter: simple
    stream: ext://sys.stdout
root:
  level: INFO
  handlers: [console]

disable_existing_loggers: false
