# The scaled set-up: PostgreSQL, Redis, stateless API processes and any number of workers
# sharing one media volume. See docs/deploy.md. Secrets come from the environment (.env):
#   VISPRO_SECRET_KEY (required), POSTGRES_PASSWORD (required).
x-vispro-env: &vispro-env
  VISPRO_ENVIRONMENT: production
  VISPRO_SECRET_KEY: ${VISPRO_SECRET_KEY:?set VISPRO_SECRET_KEY}
  VISPRO_DATA_DIR: /data
  DATABASE_URL: postgresql+psycopg://vispro:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@db:5432/vispro
  REDIS_URL: redis://redis:6379/0

services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: vispro
      POSTGRES_DB: vispro
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U vispro -d vispro"]
      interval: 5s
      timeout: 3s
      retries: 10

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  migrate:
    build: .
    environment: *vispro-env
    command: ["vispro", "migrate"]
    depends_on:
      db:
        condition: service_healthy

  api:
    build: .
    environment: *vispro-env
    command: ["uvicorn", "backend.app:create_server_app", "--factory", "--host", "0.0.0.0",
              "--port", "8000", "--workers", "${VISPRO_API_PROCESSES:-2}", "--proxy-headers"]
    ports:
      - "8000:8000"
    volumes:
      - media:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-fsS", "http://127.0.0.1:8000/api/health"]
      interval: 10s
      timeout: 3s
      retries: 5

  worker:
    build: .
    environment: *vispro-env
    command: ["vispro", "worker", "--concurrency", "1"]
    volumes:
      - media:/data
    depends_on:
      migrate:
        condition: service_completed_successfully
      redis:
        condition: service_healthy
    deploy:
      replicas: 2

volumes:
  pgdata:
  redisdata:
  media:
