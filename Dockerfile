# One image for the API and the workers. The frontend is built in a node stage.
FROM node:20-bookworm-slim AS frontend
WORKDIR /src/frontend
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
RUN npm run build

FROM python:3.11-slim-bookworm
# A CPU build of torch: pass the CPU wheel index of PyTorch as TORCH_INDEX_URL at build time.
ARG TORCH_INDEX_URL=""
ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1 BODYATLAS_DATA_DIR=/data BODYATLAS_CACHE_DIR=/data/cache \
    BODYATLAS_FRONTEND_DIR=/app/frontend/dist
# The image serves 0.0.0.0: closed by default, every request needs an API key
# (docker run ... bodyatlas keys create --name NAME); a request needing none is answered only on loopback.
ENV BODYATLAS_WRITE_REQUIRES_KEY=true BODYATLAS_READ_REQUIRES_KEY=true
RUN apt-get update && apt-get install -y --no-install-recommends libgomp1 curl && rm -rf /var/lib/apt/lists/*
WORKDIR /app
# Dependencies before code, constrained by the lock: a code change does not reinstall them.
# The package is first installed as an empty stub to resolve its runtime extras (no dev tools).
COPY backend/requirements.lock backend/pyproject.toml backend/
RUN grep -v '^torch==' backend/requirements.lock > /tmp/constraints.txt \
 && if [ -n "$TORCH_INDEX_URL" ]; then pip install torch==2.13.0 --index-url "$TORCH_INDEX_URL"; \
    else pip install torch==2.13.0; fi \
 && mkdir -p backend/bodyatlas && touch backend/bodyatlas/__init__.py \
 && pip install -c /tmp/constraints.txt 'backend[worker,postgres]' && pip uninstall -y bodyatlas
COPY backend/bodyatlas backend/bodyatlas
RUN pip install --no-deps -e 'backend[worker,postgres]'
COPY --from=frontend /src/frontend/dist /app/frontend/dist
# Build Anny's caches and the template into the image, so containers start fast.
RUN BODYATLAS_CACHE_DIR=/opt/bodyatlas-cache python -c "from bodyatlas.body.template import load_template; load_template()"
ENV BODYATLAS_CACHE_DIR=/opt/bodyatlas-cache
EXPOSE 8000
CMD ["bodyatlas", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-worker"]
