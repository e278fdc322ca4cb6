# syntax=docker/dockerfile:1
# FlowDrive* nuPlan leaderboard submission image: the devkit's submission planner server (gRPC, port 50051)
# serving `planner=flow_drive_star` from the installed flowdrive-planner package.
#
# Build from the repository root (BuildKit, the default builder since Docker 23; it also reads
# docker/Dockerfile.dockerignore):
#   docker build -f docker/Dockerfile -t flowdrive-submission:latest .
# Run (maps mounted where the devkit's server reads them, $NUPLAN_DATA_ROOT/maps):
#   docker run --gpus all --network host -v $NUPLAN_MAPS_ROOT:/data/sets/nuplan/maps flowdrive-submission:latest
# Settings are environment variables (docker/entrypoint.sh); more in the submission notes.

# A plain Ubuntu base: the CUDA torch wheels below bring their own CUDA runtime and libraries, and the NVIDIA
# container runtime adds the driver (`--gpus`, or the device request of the devkit's container manager) when the
# two NVIDIA_* variables below are set. An nvidia/cuda:*-ubuntu22.04 image works as BASE_IMAGE as well.
ARG BASE_IMAGE=ubuntu:22.04
FROM ${BASE_IMAGE}

# The devkit as published (motional/nuplan-devkit v1.2.2 and its final commit), the devkit's Python, and a torch
# that flowdrive-planner accepts (>= 2.0; the devkit's own pin, 1.9, is too old) with a matching Lightning.
ARG NUPLAN_DEVKIT_REPO=https://github.com/motional/nuplan-devkit.git
ARG NUPLAN_DEVKIT_REF=e9241677997dd86bfc0bcd44817ab04fe631405b
ARG PYTHON_VERSION=3.9
ARG MINIFORGE_URL=https://github.com/conda-forge/miniforge/releases/latest/download/Miniforge3-Linux-x86_64.sh
ARG TORCH_VERSION=2.4.1
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cu118
ARG LIGHTNING_VERSION=2.4.0
# tensorboard: imported by the devkit's scripts (the devkit got it through Lightning 1.3); 2.11 is the last release
# that accepts the devkit's grpcio 1.43 pin
ARG TENSORBOARD_VERSION=2.11.2
ARG HYDRA_VERSION=1.3.2

ENV DEBIAN_FRONTEND=noninteractive \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        build-essential ca-certificates curl git libgl1 libglib2.0-0 \
    && rm -rf /var/lib/apt/lists/*

# Python: a conda environment named `nuplan`, like the devkit's submission image, first on PATH (no `conda run`).
ENV CONDA_DIR=/opt/conda
RUN curl -fsSL -o /tmp/miniforge.sh "${MINIFORGE_URL}" \
    && bash /tmp/miniforge.sh -b -p "${CONDA_DIR}" \
    && rm /tmp/miniforge.sh \
    && "${CONDA_DIR}/bin/conda" create -y -n nuplan "python=${PYTHON_VERSION}" pip \
    && "${CONDA_DIR}/bin/conda" clean -a -y
ENV PATH=${CONDA_DIR}/envs/nuplan/bin:${CONDA_DIR}/bin:${PATH} \
    PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1

# The devkit from its source at the pinned commit, in /nuplan_devkit as in the devkit's own image.
ENV NUPLAN_DEVKIT_ROOT=/nuplan_devkit
RUN git init -q "${NUPLAN_DEVKIT_ROOT}" \
    && git -C "${NUPLAN_DEVKIT_ROOT}" fetch -q --depth 1 "${NUPLAN_DEVKIT_REPO}" "${NUPLAN_DEVKIT_REF}" \
    && git -C "${NUPLAN_DEVKIT_ROOT}" checkout -q FETCH_HEAD \
    && rm -rf "${NUPLAN_DEVKIT_ROOT}/.git"

# torch first (its own index), then the devkit's requirements.txt with two changes: Hydra 1.3 instead of the
# 1.1.0rc1 pre-release (flowdrive-planner needs a final >= 1.1; the devkit runs on 1.3), and without the notebook
# and developer tools (jupyter, jupyterlab, testbook, pre-commit, selenium, coverage, moto) that nothing on the
# submission server imports. requirements_torch.txt is replaced by the torch / Lightning pins above.
RUN pip install "torch==${TORCH_VERSION}" --index-url "${TORCH_INDEX_URL}" \
    && grep -v -E '^(hydra-core|jupyter|jupyterlab|testbook|pre-commit|selenium|coverage|moto)([=<>~ #]|$)' \
        "${NUPLAN_DEVKIT_ROOT}/requirements.txt" > /tmp/devkit-requirements.txt \
    && pip install -r /tmp/devkit-requirements.txt \
        "hydra-core==${HYDRA_VERSION}" \
        "pytorch-lightning==${LIGHTNING_VERSION}" \
        "tensorboard==${TENSORBOARD_VERSION}" \
        "torch==${TORCH_VERSION}" \
        -r "${NUPLAN_DEVKIT_ROOT}/requirements_submission.txt" \
    && pip install --no-deps -e "${NUPLAN_DEVKIT_ROOT}" \
    && pip freeze --exclude-editable | grep -v ' @ ' > /tmp/devkit-constraints.txt

# flowdrive-planner itself (a regular install: the configs and the embedded network are package data), held to the
# versions above so that it cannot move a devkit pin silently.
COPY pyproject.toml README.md /tmp/flowdrive-src/
COPY flowdrive_planner /tmp/flowdrive-src/flowdrive_planner
COPY config /tmp/flowdrive-src/config
COPY feature_builders /tmp/flowdrive-src/feature_builders
RUN pip install -c /tmp/devkit-constraints.txt /tmp/flowdrive-src \
    && rm -rf /tmp/flowdrive-src /tmp/devkit-requirements.txt

# Paths of the devkit's submission image; port of the devkit's server (the devkit's container manager may set
# another one through SUBMISSION_CONTAINER_PORT).
ENV NUPLAN_DATA_ROOT=/data/sets/nuplan \
    NUPLAN_MAPS_ROOT=/data/sets/nuplan/maps \
    NUPLAN_EXP_ROOT=/data/exp/nuplan \
    NUPLAN_MAP_VERSION=nuplan-maps-v1.0 \
    SUBMISSION_CONTAINER_PORT=50051 \
    FLOWDRIVE_DEVICE=auto
RUN mkdir -p "${NUPLAN_DATA_ROOT}" "${NUPLAN_MAPS_ROOT}" "${NUPLAN_EXP_ROOT}"

# Our entrypoint, also in place of the devkit's entrypoint_submission.sh (the file the devkit's submission
# instructions have participants edit, and the entrypoint its docker-compose.yml gives the submission service).
COPY docker/entrypoint.sh docker/check_image.py /flowdrive/
RUN chmod 0755 /flowdrive/entrypoint.sh \
    && ln -sf /flowdrive/entrypoint.sh "${NUPLAN_DEVKIT_ROOT}/nuplan/entrypoint_submission.sh" \
    && python /flowdrive/check_image.py --entrypoint /flowdrive/entrypoint.sh

WORKDIR ${NUPLAN_DEVKIT_ROOT}
EXPOSE 50051
ENTRYPOINT ["/flowdrive/entrypoint.sh"]
