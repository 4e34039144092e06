# Machine paths. Override per machine in the git-ignored conf/local/default.yaml or with
# environment variables (WILD_DRIVE_DATA, WILD_DRIVE_WEIGHTS, WILD_DRIVE_PLUGINS).
root_dir: ${oc.env:WILD_DRIVE_ROOT,.}
data_dir: ${oc.env:WILD_DRIVE_DATA,${paths.root_dir}/data}
# Where pretrained weights live (Hugging Face snapshot folders, timm weight files).
weights_dir: ${oc.env:WILD_DRIVE_WEIGHTS,${paths.root_dir}/weights}
cache_dir: ${oc.env:WILD_DRIVE_CACHE,${paths.root_dir}/.cache}
plugins_dir: ${oc.env:WILD_DRIVE_PLUGINS,null}
log_dir: ${paths.root_dir}/logs
output_dir: ${hydra:runtime.output_dir}
