"""vispro's Alembic migrations (env.py, versions/); :mod:`migrations.runner` applies them."""
