# StyleG1 deployment image: the same set-up script as a developer machine, on plain Debian Python 3.11.
# Not built in CI here (no Docker engine on the CI machine); build with: docker build -f docker/Dockerfile .
FROM python:3.11-slim-bookworm

RUN apt-get update && apt-get install -y --no-install-recommends \
        build-essential cmake git libgl1 libosmesa6 libegl1 && \
    rm -rf /var/lib/apt/lists/*

WORKDIR /opt/styleg1
COPY . /opt/styleg1
# Override for CUDA, e.g. --build-arg TORCH_SPEC="torch==2.13.0" with a CUDA index configured for pip.
ARG TORCH_SPEC=torch==2.13.0
ENV TORCH_SPEC=${TORCH_SPEC} MUJOCO_GL=osmesa
RUN bash scripts/setup.sh

# The main job on embedded defaults; ROS traffic stays on the container's loopback.
CMD ["make", "demo"]
