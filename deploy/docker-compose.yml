# The server, and (profile "train") a training job writing into the volume the server reads.
# The job publishes a version only if it beats the served default on its validation set, and
# a published version becomes the default only when promoted; the server reloads either.
#
#   docker compose -p pargcn -f deploy/docker-compose.yml up -d server               # the server
#   docker compose -p pargcn -f deploy/docker-compose.yml --profile train up train   # train
#   docker compose -p pargcn -f deploy/docker-compose.yml run --rm train \
#       model promote pargcn-d2@2 --models /models                                   # promote
#
# PARGCN_IMAGE names the image (your registry's), PARGCN_PORT the published port.
# deploy/test.sh runs all of this for real.
services:
  server:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: ${PARGCN_IMAGE:-registry.example.com/pargcn:0.1.0}
    command: ["serve"]
    environment:
      PARGCN_ADDR: 0.0.0.0:8080
      PARGCN_MODELS: /models
      PARGCN_WORKERS: "2"
      PARGCN_QUEUE: "32"
      PARGCN_TIMEOUT: "60"
      PARGCN_RELOAD_INTERVAL: "5"
      # Exposed beyond your own network: require API keys (one a line in a file, mounted as the
      # secret below); /healthz and /readyz stay open for the health check.
      # PARGCN_API_KEYS: /run/secrets/api-keys
    # secrets: [api-keys]
    ports:
      - "${PARGCN_PORT:-8080}:8080"
    volumes:
      - models:/models:ro
    healthcheck:
      test: ["CMD", "/usr/local/bin/pargcn", "healthcheck", "--addr", "127.0.0.1:8080"]
      interval: 10s
      timeout: 3s
      retries: 3
      start_period: 20s
    stop_grace_period: 40s
    restart: unless-stopped

  train:
    image: ${PARGCN_IMAGE:-registry.example.com/pargcn:0.1.0}
    profiles: ["train"]
    depends_on:
      server:
        condition: service_started
    # The run works in /models/.runs/ (skipped by the server); --resume continues an
    # interrupted one; --publish writes pargcn-d2/2 only if it beats the served default.
    command:
      - train
      - --resume
      - --prior=lpsp
      - --train=2000
      - --valid=100
      - --epochs=40
      - --out=/models/.runs/pargcn-d2/2
      - --publish=/models/pargcn-d2/2
      - --quiet
    volumes:
      - models:/models
    restart: "no"

volumes:
  models: {}

# The API keys' file, for PARGCN_API_KEYS above (uncomment both):
# secrets:
#   api-keys:
#     file: ./api-keys
