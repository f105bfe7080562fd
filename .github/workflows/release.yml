# Release: pushing a tag v* builds the sdist and the wheel, checks them, and publishes them to PyPI by
# trusted publishing (no token: PyPI trusts this workflow of this repository in the "pypi" environment,
# configured once on pypi.org). Tests run in CI (.ci/run) before a tag is pushed.
name: release

on:
  push:
    tags: ["v*"]

permissions:
  contents: read

jobs:
  build:
    runs-on: ubuntu-latest
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Install the build tools
        run: python -m pip install --upgrade build twine
      - name: The tag is the version in pyproject.toml
        run: |
          version=$(python -c "import tomllib; print(tomllib.load(open('pyproject.toml', 'rb'))['project']['version'])")
          test "v$version" = "$GITHUB_REF_NAME" || { echo "tag $GITHUB_REF_NAME != v$version (pyproject.toml)"; exit 1; }
      - name: Build the sdist and the wheel
        run: python -m build
      - name: Check them
        run: twine check --strict dist/*
      - uses: actions/upload-artifact@v4
        with:
          name: dist
          path: dist/
          if-no-files-found: error

  publish:
    needs: build
    runs-on: ubuntu-latest
    environment:
      name: pypi
      url: https://pypi.org/project/odg-env/
    permissions:
      id-token: write  # trusted publishing
    steps:
      - uses: actions/download-artifact@v4
        with:
          name: dist
          path: dist/
      - uses: pypa/gh-action-pypi-publish@release/v1
