#!/usr/bin/env bash
# FlowDrive* leaderboard submission server.
#
# Starts the devkit's submission planner (nuplan/planning/script/run_submission_planner.py): a gRPC server on
# port $SUBMISSION_CONTAINER_PORT (default 50051) that builds `planner=flow_drive_star` from the flowdrive_planner
# config package when the simulation container asks it to initialize, and answers its trajectory requests.
#
# Settings (environment):
#   SUBMISSION_CONTAINER_PORT   gRPC port (read by the devkit's server; the image sets 50051)
#   FLOWDRIVE_DEVICE            cpu | cuda | cuda:N | auto (default auto: the GPU when there is one)
#   FLOWDRIVE_NUM_THREADS       torch CPU threads (default: unset, the planner config's 1); also the default OMP_NUM_THREADS
#   FLOWDRIVE_CHECKPOINT        checkpoint file (default: unset, the planner config's default checkpoint)
#   FLOWDRIVE_CHECKPOINT_FORMAT flowdrive | official | lightning (default: unset, the planner config's default)
#   FLOWDRIVE_OUTPUT_DIR        Hydra output folder (default /tmp/flowdrive_submission)
#   FLOWDRIVE_MAPS_SOURCE       maps copied into $NUPLAN_MAPS_ROOT at start when present (the evaluation servers
#                               mount them there; default /mnt/data/nuplan-v1.1/maps)
#   NUPLAN_DEVKIT_ROOT          devkit source folder (default /nuplan_devkit)
#   FLOWDRIVE_PYTHON            interpreter (default python)
#   FLOWDRIVE_PRINT_COMMAND=1   print the server command, one argument per line, and exit (checks and tests)
# Arguments are appended as further Hydra overrides, e.g. planner.flow_drive_star.core.sampling.num_steps=4.
set -euo pipefail

PLANNER=flow_drive_star
NODE="planner.${PLANNER}"
SEARCHPATH="[pkg://flowdrive_planner.config,pkg://nuplan.planning.script.config.common,pkg://nuplan.planning.script.experiments]"
DEVKIT_ROOT="${NUPLAN_DEVKIT_ROOT:-/nuplan_devkit}"

fail() {
    echo "entrypoint.sh: $*" >&2
    exit 2
}

# A Hydra override value in single quotes (a quoted string: spaces, commas and colons stay literal).
quoted() {
    local name="$1" value="$2"
    [[ "$value" != *"'"* && "$value" != *'\'* ]] || fail "$name must not contain quotes or backslashes, got: $value"
    printf "'%s'" "$value"
}

command=(
    "${FLOWDRIVE_PYTHON:-python}" -u "${DEVKIT_ROOT}/nuplan/planning/script/run_submission_planner.py"
    "output_dir=$(quoted FLOWDRIVE_OUTPUT_DIR "${FLOWDRIVE_OUTPUT_DIR:-/tmp/flowdrive_submission}")"
    "planner=${PLANNER}"
    "hydra.searchpath=${SEARCHPATH}"
    "${NODE}.device=$(quoted FLOWDRIVE_DEVICE "${FLOWDRIVE_DEVICE:-auto}")"
)
if [[ -n "${FLOWDRIVE_NUM_THREADS:-}" ]]; then
    [[ "${FLOWDRIVE_NUM_THREADS}" =~ ^[1-9][0-9]*$ ]] ||
        fail "FLOWDRIVE_NUM_THREADS must be a positive integer, got: ${FLOWDRIVE_NUM_THREADS}"
    command+=("${NODE}.num_threads=${FLOWDRIVE_NUM_THREADS}")
    export OMP_NUM_THREADS="${OMP_NUM_THREADS:-${FLOWDRIVE_NUM_THREADS}}"
fi
if [[ -n "${FLOWDRIVE_CHECKPOINT:-}" ]]; then
    command+=("${NODE}.checkpoint_path=$(quoted FLOWDRIVE_CHECKPOINT "${FLOWDRIVE_CHECKPOINT}")")
fi
if [[ -n "${FLOWDRIVE_CHECKPOINT_FORMAT:-}" ]]; then
    [[ "${FLOWDRIVE_CHECKPOINT_FORMAT}" =~ ^[a-z_]+$ ]] ||
        fail "FLOWDRIVE_CHECKPOINT_FORMAT must be a format name, got: ${FLOWDRIVE_CHECKPOINT_FORMAT}"
    command+=("${NODE}.checkpoint_format=${FLOWDRIVE_CHECKPOINT_FORMAT}")
fi
command+=("$@")

if [[ "${FLOWDRIVE_PRINT_COMMAND:-0}" == 1 ]]; then
    printf '%s\n' "${command[@]}"
    exit 0
fi

# The evaluation servers mount the maps under /mnt/data; the devkit's server reads $NUPLAN_DATA_ROOT/maps.
MAPS_SOURCE="${FLOWDRIVE_MAPS_SOURCE:-/mnt/data/nuplan-v1.1/maps}"
if [[ -d "${MAPS_SOURCE}" && -n "${NUPLAN_MAPS_ROOT:-}" ]]; then
    mkdir -p "${NUPLAN_MAPS_ROOT}" && cp -r "${MAPS_SOURCE}/." "${NUPLAN_MAPS_ROOT}/" ||
        echo "entrypoint.sh: could not copy the maps from ${MAPS_SOURCE} to ${NUPLAN_MAPS_ROOT}" >&2
fi
MAP_VERSION_FILE="${NUPLAN_DATA_ROOT:-${HOME}/nuplan/dataset}/maps/${NUPLAN_MAP_VERSION:-nuplan-maps-v1.0}.json"
if [[ ! -f "${MAP_VERSION_FILE}" ]]; then
    echo "entrypoint.sh: warning: ${MAP_VERSION_FILE} not found; the devkit's server loads the maps at start" >&2
fi

echo "entrypoint.sh: port ${SUBMISSION_CONTAINER_PORT:-50051}: ${command[*]}" >&2
exec "${command[@]}"
