# The sar stack under Docker Compose: an eclipse/zenoh router and each service in its own container, all
# Zenoh clients of the router (multicast scouting off) over TLS, each as its role's user, so the router's
# TLS, authentication and access control (deploy/zenoh/router.json5) cover the whole stack. `sar up` runs
# the same services with the same commands and SAR_* environment on one machine; tests/test_compose.py
# holds the two to that, and validates this file (compose-spec schema, `docker-compose config`) without
# a Docker engine.
#
#   sar secure init                  # once: CA, router certificate, role users and passwords in .sar/secure
#   docker compose up --build        # then: docker compose logs -f trace
#   SAR_NAMESPACE=room2 docker compose -p room2 up
#   SAR_DOMAIN=tea docker compose up # the tea task (hddl/domains.toml) instead of tangram, as `sar up --domain tea`
#
# Each service sees only its own role's file (/run/secrets/<role>.json5, its SAR_ZENOH_CONFIG); the
# router sees the certificate, its key and the users. The files are 0600: the services run as uid 10001,
# so give that uid the role files (see docs/security.md). SAR_SECURE points elsewhere than .sar/secure.
name: sar

x-sar: &sar
  image: sar:latest
  build: .
  restart: unless-stopped
  depends_on:
    router:
      condition: service_started

x-env: &env
  SAR_ZENOH_MODE: client
  SAR_ZENOH_CONNECT: tls/router:7447
  SAR_ZENOH_MULTICAST: "false"
  SAR_NAMESPACE: ${SAR_NAMESPACE:-default}
  SAR_LOG_LEVEL: ${SAR_LOG_LEVEL:-info}

services:
  router:
    # The image's minor version matches the eclipse-zenoh wheel the services use.
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/zenoh/router.json5"]
    volumes:
      - ./deploy/zenoh/router.json5:/etc/zenoh/router.json5:ro
    secrets: [router.pem, router.key, users.txt]
    ports:
      # `sar trace` on the host: SAR_ZENOH_CONNECT=tls/127.0.0.1:7447
      # SAR_ZENOH_CONFIG=.sar/secure/roles/observer.json5 (the certificate names 127.0.0.1)
      - "127.0.0.1:7447:7447/tcp"
    restart: unless-stopped
    # No healthcheck: the REST plugin that answered one would bypass the policy. A service that starts
    # before the router listens fails to connect, exits 1 and is restarted (restart: unless-stopped).

  # Observers first, so they see everything from the start.
  recorder:
    <<: *sar
    command: ["python", "-m", "services.recorder", "--out", "/data"]
    environment: { <<: *env, SAR_INSTANCE: recorder, SAR_ZENOH_CONFIG: /run/secrets/observer.json5 }
    secrets: [observer.json5]
    volumes:
      - recordings:/data

  trace:
    <<: *sar
    command: ["python", "-m", "sar.cli", "trace"]
    environment: { <<: *env, SAR_INSTANCE: trace, SAR_ZENOH_CONFIG: /run/secrets/observer.json5 }
    secrets: [observer.json5]

  planner:
    <<: *sar
    command: ["python", "-m", "services.planner", "--domain", "${SAR_DOMAIN:-tangram}"]
    environment: { <<: *env, SAR_INSTANCE: planner, SAR_ZENOH_CONFIG: /run/secrets/planner.json5 }
    secrets: [planner.json5]

  # The robots: each bridge drives its robot's simulator, which speaks the robot's own protocol (Misty:
  # HTTP + WebSocket, NAO: NAOqi over qi). For a real robot, drop its simulator and point the bridge at
  # it (--misty http://<ip>, --nao tcp://<ip>:9559), as `sar up --misty URL / --nao URL` does.
  misty-sim:
    <<: *sar
    command: ["python", "-m", "services.misty_bridge.simulator", "--host", "0.0.0.0", "--port", "8080"]
    environment: { <<: *env, SAR_INSTANCE: misty-sim }

  nao-sim:
    <<: *sar
    command: ["python", "-m", "services.nao_bridge.simulator", "--host", "0.0.0.0", "--port", "9559"]
    environment: { <<: *env, SAR_INSTANCE: nao-sim }

  # Reachy Mini's simulator is the vendor's own daemon in its mockup simulation (kept off the network:
  # no telemetry, no mDNS); for a real robot, --reachy http://<host>:8000.
  reachy-sim:
    <<: *sar
    command: ["python", "-m", "services.reachy_bridge.simulator", "--host", "0.0.0.0", "--port", "8000"]
    environment: { <<: *env, SAR_INSTANCE: reachy-sim }

  misty:
    <<: *sar
    command: ["python", "-m", "services.misty_bridge", "--misty", "http://misty-sim:8080", "--robot", "misty", "--http", "off"]
    environment: { <<: *env, SAR_INSTANCE: misty, SAR_ZENOH_CONFIG: /run/secrets/bridge-misty.json5 }
    secrets: [bridge-misty.json5]
    depends_on:
      router: { condition: service_started }
      misty-sim: { condition: service_started }

  nao:
    <<: *sar
    command: ["python", "-m", "services.nao_bridge", "--nao", "tcp://nao-sim:9559", "--robot", "nao", "--http", "off"]
    environment: { <<: *env, SAR_INSTANCE: nao, SAR_ZENOH_CONFIG: /run/secrets/bridge-nao.json5 }
    secrets: [bridge-nao.json5]
    depends_on:
      router: { condition: service_started }
      nao-sim: { condition: service_started }

  reachy:
    <<: *sar
    command: ["python", "-m", "services.reachy_bridge", "--reachy", "http://reachy-sim:8000", "--robot", "reachy", "--http", "off"]
    environment: { <<: *env, SAR_INSTANCE: reachy, SAR_ZENOH_CONFIG: /run/secrets/bridge-reachy.json5 }
    secrets: [bridge-reachy.json5]
    depends_on:
      router: { condition: service_started }
      reachy-sim: { condition: service_started }

  decider:
    <<: *sar
    command: ["python", "-m", "services.decider", "--domain", "${SAR_DOMAIN:-tangram}"]
    environment: { <<: *env, SAR_INSTANCE: decider, SAR_ZENOH_CONFIG: /run/secrets/decider.json5 }
    secrets: [decider.json5]
    depends_on:
      router: { condition: service_started }
      planner: { condition: service_started }
      misty: { condition: service_started }
      nao: { condition: service_started }
      reachy: { condition: service_started }

  reactive:
    <<: *sar
    command: ["python", "-m", "services.reactive", "--robot", "misty", "--robot", "nao", "--robot", "reachy"]
    environment: { <<: *env, SAR_INSTANCE: reactive, SAR_ZENOH_CONFIG: /run/secrets/reactive.json5 }
    secrets: [reactive.json5]
    depends_on:
      router: { condition: service_started }
      misty: { condition: service_started }
      nao: { condition: service_started }
      reachy: { condition: service_started }

  perception:
    <<: *sar
    # The task's simulated user writes state/<domain>, as its role perception-<domain>.
    command: ["python", "-m", "services.perception", "--domain", "${SAR_DOMAIN:-tangram}", "--seed", "1", "--repeat"]
    environment:
      <<: *env
      SAR_INSTANCE: perception
      SAR_ZENOH_CONFIG: "/run/secrets/perception-${SAR_DOMAIN:-tangram}.json5"
    secrets: ["perception-${SAR_DOMAIN:-tangram}.json5"]
    depends_on:
      router: { condition: service_started }
      decider: { condition: service_started }

volumes:
  recordings:

secrets:
  router.pem: { file: "${SAR_SECURE:-./.sar/secure}/router.pem" }
  router.key: { file: "${SAR_SECURE:-./.sar/secure}/router.key" }
  users.txt: { file: "${SAR_SECURE:-./.sar/secure}/users.txt" }
  observer.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/observer.json5" }
  planner.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/planner.json5" }
  bridge-misty.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/bridge-misty.json5" }
  bridge-nao.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/bridge-nao.json5" }
  bridge-reachy.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/bridge-reachy.json5" }
  decider.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/decider.json5" }
  reactive.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/reactive.json5" }
  perception-tangram.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/perception-tangram.json5" }
  perception-tea.json5: { file: "${SAR_SECURE:-./.sar/secure}/roles/perception-tea.json5" }

