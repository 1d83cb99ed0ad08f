"""Sites: relevance from geometry (GeoJSON, shapely) and GeoTIFFs (docs/sites.md).

:func:`load_site` reads a FeatureCollection of weighted points, lines and polygons in
metres, or a georeferenced GeoTIFF (the ``geo`` extra), into a :class:`Site`: the
normalised relevance map with its extent. The env's ``relevance_map=`` takes either, and
:func:`rasterise` puts any list of :class:`Feature` onto a grid.
"""

from swarm_patrol.geo.features import Feature, rasterise
from swarm_patrol.geo.site import Site, is_site_source, load_site

__all__ = ["Feature", "Site", "is_site_source", "load_site", "rasterise"]
