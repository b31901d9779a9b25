# `docker compose -f docker/compose.yaml up --build`: the service on
# http://localhost:8080 (docs at /docs, metrics at /metrics). Every limit is
# a GLOVETRACK_* variable; see `glovetrack serve --help`.
services:
  glovetrack:
    build:
      context: ..
      dockerfile: Dockerfile
    image: glovetrack:latest
    # Published on this machine's loopback only: other hosts cannot reach
    # it. Publish on all addresses only behind tokens (below) or a proxy.
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      GLOVETRACK_ADDR: "0.0.0.0:8080"
      GLOVETRACK_LOG_JSON: "true"
      # Browser pages allowed to use the API and open streams (comma-separated);
      # the service's own page is always allowed.
      GLOVETRACK_ALLOWED_ORIGINS: "http://localhost:8080"
      GLOVETRACK_MAX_SESSIONS: "1024"
      GLOVETRACK_SESSION_IDLE_SECS: "600"
      # Bearer tokens: write one a line to glovetrack-tokens.txt beside this
      # file (readable by the container's user, uid 10001), e.g.
      #   openssl rand -hex 32 > docker/glovetrack-tokens.txt
      # then uncomment this line and the two `secrets` entries below.
      # GLOVETRACK_TOKEN_FILE: "/run/secrets/glovetrack_tokens"
    # secrets: [glovetrack_tokens]
    read_only: true
    # Job results are files: a writable temporary folder.
    tmpfs: [/tmp]
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
# secrets:
#   glovetrack_tokens:
#     file: ./glovetrack-tokens.txt

  # `docker compose -f docker/compose.yaml --profile cluster up --build`:
  # also three replicas sharing one Redis behind nginx, on
  # http://localhost:8090. See docs/cluster.md.
  redis:
    profiles: [cluster]
    image: redis:7-bookworm
    # Queued jobs and their results survive a Redis restart.
    command: ["redis-server", "--appendonly", "yes"]
    read_only: true
    volumes: [redis-data:/data]
    networks: [cluster]
    restart: unless-stopped
  glovetrack-1: &replica
    profiles: [cluster]
    image: glovetrack:latest
    build:
      context: ..
      dockerfile: Dockerfile
    environment: &replica-environment
      GLOVETRACK_ADDR: "0.0.0.0:8080"
      GLOVETRACK_LOG_JSON: "true"
      GLOVETRACK_STORE: "redis://redis:6379/"
      GLOVETRACK_REPLICA: "glovetrack-1"
      # nginx's address on the compose network: clients are counted by the
      # address it forwards for.
      GLOVETRACK_TRUSTED_PROXIES: "172.28.0.10"
      GLOVETRACK_ALLOWED_ORIGINS: "http://localhost:8090"
    networks: [cluster]
    depends_on: [redis]
    read_only: true
    tmpfs: [/tmp]
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    stop_signal: SIGTERM
    stop_grace_period: 10s
    restart: unless-stopped
  glovetrack-2:
    <<: *replica
    environment:
      <<: *replica-environment
      GLOVETRACK_REPLICA: "glovetrack-2"
  glovetrack-3:
    <<: *replica
    environment:
      <<: *replica-environment
      GLOVETRACK_REPLICA: "glovetrack-3"
  nginx:
    profiles: [cluster]
    image: nginx:1.27-bookworm
    volumes: ["./nginx.conf:/etc/nginx/nginx.conf:ro"]
    ports:
      - "127.0.0.1:8090:8080"
    networks:
      cluster:
        ipv4_address: 172.28.0.10
    depends_on: [glovetrack-1, glovetrack-2, glovetrack-3]
    restart: unless-stopped

networks:
  cluster:
    ipam:
      config:
        - subnet: 172.28.0.0/24

volumes:
  redis-data: {}
