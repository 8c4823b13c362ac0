"""Import and export of body models: URDF, bioMod (biorbd) and yeadon measurements.

Every importer returns an :class:`~generator.interop.tree.ImportResult`: the
model as a TOML-ready dictionary, the validated :class:`~generator.model.Model`
and the list of warnings (what the source had that spacegen does not use).
Every exporter returns the file text and its warnings.  See docs/interop.md.

- :mod:`.urdf`: ``import_urdf`` and ``export_urdf`` (xml.etree);
- :mod:`.biomod`: ``import_biomod`` (own parser), ``export_biomod``, and the
  conversions between our trunk state and biorbd's root coordinates;
- :mod:`.yeadon_import`: ``import_yeadon`` (through the yeadon package);
- :mod:`.commands`: the ``spacegen import`` and ``spacegen export`` subcommands.
"""
