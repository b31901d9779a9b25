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
