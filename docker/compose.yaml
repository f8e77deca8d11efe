# gcs-planner beyond one machine (SPEC §9, docs/deploy.md): two planning service instances
# behind one port (nginx), sharing their jobs through PostgreSQL and planning them on a Dask
# cluster of two workers; next to an ArduPilot SITL copter for uploads.
#   docker compose -f docker/compose.yaml up --build
#   scripts/curl/plan.sh scenarios/paper-30.json          # -> job ID (any instance takes it)
#   scripts/curl/upload.sh ID tcp:sitl:5760
# Every container but SITL runs our image (docker/Dockerfile). Set POSTGRES_PASSWORD and
# GCS_API_KEY (in the environment or an .env file beside this one) before exposing port 8000
# beyond the host's loopback. The SITL image is a community build of ArduCopter SITL that
# serves MAVLink on TCP 5760; set SITL_IMAGE to use another.
name: gcs-planner

x-image: &image
  build:
    context: ..
    dockerfile: docker/Dockerfile
  image: gcs-planner:latest
  restart: unless-stopped
  read_only: true
  tmpfs:
    - /tmp
  security_opt:
    - no-new-privileges:true
  cap_drop:
    - ALL

x-planner: &planner
  <<: *image
  environment: &planner-environment
    GCS_STORE: postgresql://gcs:${POSTGRES_PASSWORD:-gcs-planner}@postgres:5432/gcs
    GCS_EXECUTOR: dask://dask-scheduler:8786
    # jobs each instance has on the cluster at once: 2 instances x 1 = the cluster's 2 worker
    # threads, so that a job beyond them waits in the store's queue (GCS_MAX_QUEUE)
    GCS_WORKERS: ${GCS_WORKERS:-1}
    GCS_MAX_QUEUE: ${GCS_MAX_QUEUE:-32}
    GCS_LEASE_S: ${GCS_LEASE_S:-30}
    GCS_API_KEY: ${GCS_API_KEY:-}
    # DEMs: the same directory on the instances (PUT /terrain writes it) and the workers
    GCS_TERRAIN_DIR: /terrain
    # uploads may go to loopback and to the SITL container (by name and port only)
    GCS_UPLOAD_ALLOW: "127.0.0.0/8,::1,localhost,sitl:5760"
  expose:
    - "8000"
  volumes:
    - terrain:/terrain
  depends_on:
    postgres:
      condition: service_healthy
    dask-scheduler:
      condition: service_healthy

x-dask-worker: &dask-worker
  <<: *image
  entrypoint: ["dask", "worker"]
  environment:
    # the kernels' compiled code (numba), in the tmpfs: the image is read only
    NUMBA_CACHE_DIR: /tmp/numba-cache
  volumes:
    - terrain:/terrain:ro
  depends_on:
    dask-scheduler:
      condition: service_healthy
  healthcheck:
    test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8788/health', timeout=2)"]
    interval: 15s
    timeout: 3s
    start_period: 30s

services:
  lb:
    image: nginx:1.27-alpine
    volumes:
      - ./nginx.conf:/etc/nginx/nginx.conf:ro
    ports:
      - "127.0.0.1:8000:8000"   # the one port of the service, on the host's loopback only
    depends_on:
      - planner-1
      - planner-2
    restart: unless-stopped

  planner-1: *planner
  planner-2: *planner

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: gcs
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-gcs-planner}
      POSTGRES_DB: gcs
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "gcs", "-d", "gcs"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  dask-scheduler:
    <<: *image
    entrypoint: ["dask", "scheduler"]
    command: ["--host", "0.0.0.0", "--port", "8786", "--dashboard-address", ":8787"]
    expose:
      - "8786"
      - "8787"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8787/health', timeout=2)"]
      interval: 5s
      timeout: 3s
      retries: 10
      start_period: 10s

  dask-worker-1:
    <<: *dask-worker
    command: ["tcp://dask-scheduler:8786", "--nthreads", "1", "--name", "worker-1",
              "--dashboard-address", ":8788", "--local-directory", "/tmp"]

  dask-worker-2:
    <<: *dask-worker
    command: ["tcp://dask-scheduler:8786", "--nthreads", "1", "--name", "worker-2",
              "--dashboard-address", ":8788", "--local-directory", "/tmp"]

  sitl:
    image: ${SITL_IMAGE:-radarku/ardupilot-sitl:latest}
    # home at the scenarios' default geo origin (SPEC §1), so missions start where SITL stands
    environment:
      LAT: "-35.363261"
      LON: "149.16523"
      ALT: "584"
      DIR: "0"
      VEHICLE: ArduCopter
    expose:
      - "5760"
    ports:
      - "127.0.0.1:5760:5760"   # for a ground station on the host (QGroundControl, MAVProxy)
    restart: unless-stopped

volumes:
  postgres-data:
  terrain:
