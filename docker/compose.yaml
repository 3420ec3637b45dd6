# A live mission in containers: the planning service, which is also the zenoh hub (every
# robot logs in with its own credentials, under access control: docs/security.md "Zenoh"),
# and five simulated robots r0..r4 connected to it. The service creates mission
# ${MISSION:-m1} at start-up and writes each robot's login into the `credentials` volume,
# one folder per robot; each robot's container mounts its own folder only. The robots
# drive the mission to completion and exit. From the repository root:
#
#   export MRCUSSP_COMPOSE_TOKENS="ops operator $(python3 -c 'import secrets; print(secrets.token_urlsafe(32))')"
#   docker compose -f docker/compose.yaml up --build -d
#   curl -s -H "Authorization: Bearer ${MRCUSSP_COMPOSE_TOKENS##* }" http://127.0.0.1:8000/missions/m1
#
# Ports, environment and knobs: README.md, section "Containers". tests/test_docker.py checks
# this file statically and runs the same commands as local processes.
name: mrcussp

x-build: &build
  context: ..
  dockerfile: docker/Dockerfile

# the robots: one service per robot id (the mission names its robots r0..r4; robot rN
# starts at the domain's start N). For more or fewer robots, add or remove rN services
# (each with its own credentials subpath) and set "robots" in MRCUSSP_STARTUP_MISSION.
x-agent: &agent
  build: *build
  image: mrcussp:local
  environment:
    MRCUSSP_AGENT_MISSION: ${MISSION:-m1}
    MRCUSSP_AGENT_CONNECT: tcp/service:7447
    MRCUSSP_AGENT_DOMAIN: ${DOMAIN:-salp-hardware}
    MRCUSSP_AGENT_TRUE_CONTEXT: ${TRUE_CONTEXT:-coral-sensitive}
    MRCUSSP_AGENT_SEED: "0"
    MRCUSSP_AGENT_SPEED: "4"
    MRCUSSP_AGENT_CREDENTIALS: /credentials/credentials.json
  depends_on:
    service:
      condition: service_healthy
  healthcheck:
    disable: true
  init: true
  restart: on-failure

services:
  service:
    build: *build
    image: mrcussp:local
    command: ["serve"]
    environment:
      # the hub: every interface of the container (published on the host's loopback only)
      MRCUSSP_ZENOH_LISTEN: tcp/0.0.0.0:7447
      MRCUSSP_ZENOH_AUTH: usrpwd
      MRCUSSP_ZENOH_SLOTS: "256"
      MRCUSSP_STARTUP_CREDENTIALS_DIR: /credentials
      MRCUSSP_TOKENS_FILE: /run/secrets/tokens
      MRCUSSP_WORKERS: "2"
      MRCUSSP_MISSION_START_TIMEOUT: "120"
      MRCUSSP_STARTUP_MISSION: >-
        {"id": "${MISSION:-m1}", "domain": "${DOMAIN:-salp-hardware}", "robots": 5,
        "true_context": "${TRUE_CONTEXT:-coral-sensitive}"}
    secrets:  # copied into the container for the image's user only
      - {source: tokens, uid: "10001", gid: "10001", mode: 0400}
    ports:
      - "127.0.0.1:8000:8000"
      - "127.0.0.1:7447:7447"
    volumes:
      - missions:/data
      - credentials:/credentials
    init: true
    restart: unless-stopped

  r0:
    <<: *agent
    command: ["agent", "--id", "r0"]
    volumes:
      - {type: volume, source: credentials, target: /credentials, read_only: true, volume: {subpath: r0}}
  r1:
    <<: *agent
    command: ["agent", "--id", "r1"]
    volumes:
      - {type: volume, source: credentials, target: /credentials, read_only: true, volume: {subpath: r1}}
  r2:
    <<: *agent
    command: ["agent", "--id", "r2"]
    volumes:
      - {type: volume, source: credentials, target: /credentials, read_only: true, volume: {subpath: r2}}
  r3:
    <<: *agent
    command: ["agent", "--id", "r3"]
    volumes:
      - {type: volume, source: credentials, target: /credentials, read_only: true, volume: {subpath: r3}}
  r4:
    <<: *agent
    command: ["agent", "--id", "r4"]
    volumes:
      - {type: volume, source: credentials, target: /credentials, read_only: true, volume: {subpath: r4}}

# the operator's (and viewers') HTTP tokens: the content of a tokens file
# ("<name> <role> <token>" per line), taken from the host's environment
secrets:
  tokens:
    environment: MRCUSSP_COMPOSE_TOKENS

volumes:
  missions:
  credentials:
