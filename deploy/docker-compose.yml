# The server, and (profile "train") a training job writing checkpoints into the volume the
# server reads; the server reloads when a new version appears there.
#
#   docker compose -f deploy/docker-compose.yml up -d                 # the server
#   docker compose -f deploy/docker-compose.yml --profile train up train   # train a model
name: pargcn
services:
  server:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: pargcn:latest
    command: ["serve"]
    environment:
      PARGCN_ADDR: 0.0.0.0:8080
      PARGCN_MODELS: /models
      PARGCN_WORKERS: "2"
      PARGCN_QUEUE: "32"
      PARGCN_TIMEOUT: "60"
      PARGCN_RELOAD_INTERVAL: "5"
    ports:
      - "8080:8080"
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
    image: pargcn:latest
    profiles: ["train"]
    depends_on:
      server:
        condition: service_started
    # A new version directory under /models/pargcn-d2/; --resume continues an interrupted run.
    command:
      - train
      - --resume
      - --prior=lpsp
      - --train=2000
      - --valid=100
      - --epochs=40
      - --out=/models/pargcn-d2/2
      - --quiet
    volumes:
      - models:/models
    restart: "no"

volumes:
  models: {}
