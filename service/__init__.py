"""The mrcussp planning service (FastAPI): ``mrcussp serve`` or ``service.app:create_app``."""
