"""Toolbox packing: an example collaboration domain packaged outside the platform (issue 22).

The robot takes tools from its workbench and hands them over on a tray; the participant packs
them into the toolbox. What the participant prefers is *how*: heavy tools first or light ones,
one tool at a time on the tray, the tape last. The platform finds this package through its
``implied_study.domains`` entry point (pyproject.toml) and needs no edit of its own.
"""

from app.domains.plugin import DomainPlugin
from implied_toolbox import scene
from implied_toolbox.rules import DOMAIN
from implied_toolbox.words import WORDS

__all__ = ["PLUGIN"]

# rules + words + scene: enough to serve participants; no simulated-human preset (the paper
# gives no targets for this task: simulate with --human-model boltzmann) and no LLM prompt.
PLUGIN = DomainPlugin(rules=DOMAIN, words=WORDS, scene=scene)
