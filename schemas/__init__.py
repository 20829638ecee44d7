"""fiton-usd's codeless USD schemas, shipped as package data (``fiton_usd.schemas``).

``plugInfo.json`` and ``generatedSchema.usda`` here are what USD reads; ``schema.usda``
is their source. Other USD tools find them through ``PXR_PLUGINPATH_NAME``:
``export PXR_PLUGINPATH_NAME=$(python -c "import fiton_usd.usd as u; print(u.SCHEMA_DIR)")``.
"""
