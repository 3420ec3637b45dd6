# syntax=docker/dockerfile:1
#
# One image for the planning service (`mrcussp serve`, the default command) and the
# simulated robots (`mrcussp agent`). The build context is the repository root:
#
#   docker build -f docker/Dockerfile -t mrcussp:local .
#
# docker/compose.yaml builds it that way (the service is the zenoh hub there); README.md "Containers" documents ports and
# environment. tests/test_docker.py checks this file statically and runs its commands.

# --- builder: the project's wheel and the wheels of everything the [service] extra needs
FROM python:3.11-slim AS builder
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# gcc builds the compiled kernels (planner/_kernel/: LA*, counts, conflict scans; setup.py) into the wheel;
# the runtime stage has no compiler and needs none
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends gcc libc6-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY planner ./planner
COPY schemas ./schemas
COPY service ./service
COPY robot_agent ./robot_agent
COPY mrcussp ./mrcussp
RUN pip wheel --wheel-dir /wheels ".[service]"

# --- runtime: the wheels installed offline, run as an unprivileged user
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
# offline from the builder's wheels: the versions are the ones the builder resolved
# hadolint ignore=DL3013
RUN --mount=type=bind,from=builder,source=/wheels,target=/wheels \
    pip install --no-index --find-links /wheels "mrcussp[service]"
RUN groupadd --gid 10001 mrcussp \
    && useradd --create-home --uid 10001 --gid 10001 mrcussp \
    && mkdir -p /data /credentials \
    && chown mrcussp:mrcussp /data /credentials \
    && chmod 0700 /credentials
# the service binds every interface of the container; missions persist under /data (a
# named volume mounted there, or at /credentials, starts with this owner and mode)
ENV MRCUSSP_HOST=0.0.0.0 \
    MRCUSSP_PORT=8000 \
    MRCUSSP_MISSIONS_DB=/data/missions.sqlite3
USER 10001:10001
WORKDIR /home/mrcussp
# HTTP, and the zenoh hub when MRCUSSP_ZENOH_LISTEN names tcp/0.0.0.0:7447 (compose)
EXPOSE 8000 7447
# no curl in the slim image: the healthcheck is Python's urllib (fails on any non-2xx)
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request as u; u.urlopen('http://127.0.0.1:%s/healthz' % os.environ.get('MRCUSSP_PORT', '8000'), timeout=4)"]
ENTRYPOINT ["mrcussp"]
CMD ["serve"]
