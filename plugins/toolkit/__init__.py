"""The toolkit for stage authors, above all anatomy templates: the embedded contour tree
(``body_graph``), centre lines, girdles and joint placement (``anatomy``), trunk and limb
chains (``limbs``), head and neck, and parameter checks. Its API is versioned with
:data:`TOOLKIT_VERSION` (docs/plugins.md says what a change of it means).
"""


#: version of the toolkit's public API: the major number changes when a signature does
TOOLKIT_VERSION = "1.0"
