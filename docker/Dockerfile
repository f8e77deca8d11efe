# gcs-planner planning service: python:3.11-slim, installed from the hashed lock
# (requirements/run.lock) into a virtual environment, runs as a non-root user.
#   docker build -f docker/Dockerfile -t gcs-planner .        (from the repository root)
#   docker run --rm -p 127.0.0.1:8000:8000 -v gcs-data:/data gcs-planner
# Jobs, results and upload outcomes live in /data/jobs.sqlite3 (a volume: they survive restarts).
# The same image runs a Dask scheduler or worker (`dask scheduler`, `dask worker`: the cluster
# extra is in the lock) for GCS_EXECUTOR=dask://... (docker/compose.yaml, docs/deploy.md);
# /terrain is where compose mounts the DEMs the instances and the workers share: GCS_TERRAIN_DIR
# (PUT /terrain/{name} writes there); it holds the committed dem-valley.tif, so that
# scenarios/dem-valley.json plans as it is (a new volume mounted there starts with it). The page's
# scenarios are the committed ones (GCS_SCENARIO_DIR, read only).

FROM python:3.11-slim AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1
RUN python -m venv /opt/gcs-planner/venv
WORKDIR /src
# the dependencies first, in a layer of their own that a change of the code leaves cached
COPY requirements/run.lock requirements/run.lock
RUN /opt/gcs-planner/venv/bin/pip install --no-cache-dir --require-hashes -r requirements/run.lock
COPY pyproject.toml README.md ./
COPY gcs_planner ./gcs_planner
COPY api ./api
RUN /opt/gcs-planner/venv/bin/pip install --no-cache-dir --no-deps . \
 && /opt/gcs-planner/venv/bin/pip check
# numba's machine code for the planner's kernels, compiled once here (about 15 s) and not on a
# container's first plan; the same path in the image, where the service's user may add to it
# (numba compiles again for a CPU whose features differ from the build machine's)
ENV NUMBA_CACHE_DIR=/opt/gcs-planner/numba-cache
RUN /opt/gcs-planner/venv/bin/gcs-planner warmup

FROM python:3.11-slim
ENV PATH=/opt/gcs-planner/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    OMP_NUM_THREADS=1 \
    NUMBA_CACHE_DIR=/opt/gcs-planner/numba-cache \
    GCS_HOST=0.0.0.0 \
    GCS_PORT=8000 \
    GCS_STORE=sqlite:////data/jobs.sqlite3 \
    GCS_TERRAIN_DIR=/terrain \
    GCS_SCENARIO_DIR=/opt/gcs-planner/scenarios
RUN groupadd --system --gid 10001 gcs \
 && useradd --system --uid 10001 --gid gcs --home-dir /data --no-create-home --shell /usr/sbin/nologin gcs \
 && mkdir -p /data /terrain && chown gcs:gcs /data /terrain
# the same path as in the build stage, on the same base image: the venv moves as it is
COPY --from=build /opt/gcs-planner/venv /opt/gcs-planner/venv
COPY --from=build --chown=gcs:gcs /opt/gcs-planner/numba-cache /opt/gcs-planner/numba-cache
COPY scenarios /opt/gcs-planner/scenarios
COPY --chown=gcs:gcs scenarios/dem-valley.tif /terrain/dem-valley.tif
USER gcs:gcs
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8000
# Inside the container the service binds 0.0.0.0 so that the port can be published; publish it
# on the host's loopback (as compose.yaml does) or set GCS_API_KEY before exposing it further.
HEALTHCHECK --interval=15s --timeout=3s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2)"]
ENTRYPOINT ["gcs-planner"]
CMD ["serve"]
