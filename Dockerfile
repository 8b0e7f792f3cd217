# The browser workbench on port 8080, from the wheel (robot cells and parts inside the package).
#   docker build -t workbench .  &&  docker run --rm -p 8080:8080 workbench   ->  http://localhost:8080
# Stage 1 builds the wheel; stage 2 installs only the wheel and its dependencies (no checkout, not editable).
FROM python:3.11-slim AS build
WORKDIR /src
COPY pyproject.toml setup.py README.md ./
COPY workbench ./workbench
COPY robots ./robots
COPY parts ./parts
RUN pip wheel --no-cache-dir --no-deps --wheel-dir /dist .

FROM python:3.11-slim
COPY --from=build /dist /dist
RUN pip install --no-cache-dir /dist/*.whl && rm -rf /dist
RUN useradd --create-home workbench
USER workbench
WORKDIR /home/workbench
EXPOSE 8080
# Inside the container the server must listen on all interfaces for the port mapping to reach it.
CMD ["workbench", "serve", "--host", "0.0.0.0", "--port", "8080"]
