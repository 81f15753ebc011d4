"""The tabletop's bodies, built from code: a static table, letters of box strokes, kinematic
coloured bowls, a floating kinematic suction cup and the cup's collision-free anchor.

A mixin of :class:`lgrl.explorllm.tabletop.base.LetterTabletopEnv` (ManiSkill builds a scene in
the env's ``_load_scene``); the geometry it builds from is stated here once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import sapien
import sapien.physx
import sapien.render
from mani_skill.utils.structs.actor import Actor

from lgrl.explorllm.letters import add_letter_to_builder
from lgrl.explorllm.tabletop.palette import TABLE_COLOR

# SAPIEN cylinders lie along their local x-axis; this rotation (90 deg about y) stands them up.
X_TO_Z = sapien.Pose(q=[math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0])
#: Where a per-env body is built before the episode places it (out of the camera's view).
BUILD_POSE = sapien.Pose(p=[0.0, -0.5, 0.1])


def sub_scene_entities(actor: Actor) -> list[sapien.Entity]:
    """The SAPIEN entity of ``actor`` in each sub-scene, in env order.

    ManiSkill's ``Actor`` (3.0) keeps them in its private ``_objs`` and offers no public accessor;
    the suction drives (joints between two entities) and the contact reports (named by entity)
    need the entities themselves. This is the one place that reads it."""
    entities: list[sapien.Entity] = actor._objs
    return entities


def dynamic_body(entity: sapien.Entity) -> sapien.physx.PhysxRigidDynamicComponent:
    """The entity's PhysX dynamic rigid body (SAPIEN's public component lookup)."""
    body: sapien.physx.PhysxRigidDynamicComponent = entity.find_component_by_type(
        sapien.physx.PhysxRigidDynamicComponent
    )
    return body


class TabletopScene:
    """Builds the scene; declares the env attributes it relies on (ManiSkill's ``BaseEnv`` sets
    ``scene`` and ``num_envs``)."""

    scene: Any
    num_envs: int
    letter_names: tuple[str, ...]

    num_letters: int = 3
    num_bowls: int = 3
    # Table and workspace (metres).
    table_half_size: float = 0.6
    workspace_half: float = 0.28
    # Bowls.
    bowl_inner_radius: float = 0.06
    bowl_wall_thickness: float = 0.006
    bowl_wall_height: float = 0.035
    bowl_base_thickness: float = 0.004
    bowl_wall_segments: int = 16
    # Letters.
    letter_density: float = 400.0
    letter_friction: float = 0.8
    # Suction cup: a square of half-width cup_radius, cup_length tall, its origin at its tip.
    cup_radius: float = 0.007
    cup_length: float = 0.02
    cup_home: tuple[float, float, float] = (0.5, 0.5, 0.3)  # out of the camera's view

    @property
    def bowl_outer_radius(self) -> float:
        return self.bowl_inner_radius + self.bowl_wall_thickness

    def _load_scene(self, options: dict[str, Any]) -> None:
        self.table = self._build_table()
        friction = self.letter_friction
        self._letter_physx_material = sapien.physx.PhysxMaterial(
            static_friction=friction, dynamic_friction=friction, restitution=0.0
        )
        self.letters: list[Actor] = []
        self._letter_materials: list[list[list[Any]]] = []
        for name in self.letter_names:
            actor, materials = self._build_per_env(f"letter_{name}", self._letter_builder(name))
            self.letters.append(actor)
            self._letter_materials.append(materials)
        self.bowls: list[Actor] = []
        self._bowl_materials: list[list[list[Any]]] = []
        for b in range(self.num_bowls):
            actor, materials = self._build_per_env(
                f"bowl_{b}", self._bowl_builder, kinematic=True, n_materials=2
            )
            self.bowls.append(actor)
            self._bowl_materials.append(materials)
        self.cup = self._build_cup()
        anchor = self.scene.create_actor_builder()
        anchor.set_initial_pose(sapien.Pose(p=list(self.cup_home)))
        self.suction_anchor = anchor.build_kinematic(name="suction_anchor")
        self._index_bodies()

    def _build_table(self) -> Actor:
        builder = self.scene.create_actor_builder()
        half = [self.table_half_size, self.table_half_size, 0.05]
        pose = sapien.Pose(p=[0.0, 0.0, -0.05])
        builder.add_box_collision(pose=pose, half_size=half)
        wood = sapien.render.RenderMaterial(base_color=[*TABLE_COLOR, 1.0], roughness=0.9)
        builder.add_box_visual(pose=pose, half_size=half, material=wood)
        builder.set_initial_pose(sapien.Pose())
        table: Actor = builder.build_static(name="table")
        return table

    def _build_per_env(
        self,
        name: str,
        add_shapes: Callable[[Any, list[Any]], None],
        kinematic: bool = False,
        n_materials: int = 1,
    ) -> tuple[Actor, list[list[Any]]]:
        """One actor per sub-scene, each with its own render materials so that colours can differ
        per env (a builder shares one material object across the sub-scenes it builds)."""
        actors, materials = [], []
        for i in range(self.num_envs):
            builder = self.scene.create_actor_builder()
            material = [
                sapien.render.RenderMaterial(base_color=[0.5, 0.5, 0.5, 1.0], roughness=0.8)
                for _ in range(n_materials)
            ]
            add_shapes(builder, material)
            builder.set_initial_pose(BUILD_POSE)
            if self.num_envs > 1:
                builder.set_scene_idxs([i])
            suffix = f"-{i}" if self.num_envs > 1 else ""
            build = builder.build_kinematic if kinematic else builder.build
            actors.append(build(name=name + suffix))
            materials.append(material)
        actor = actors[0] if self.num_envs == 1 else Actor.merge(actors, name=name)
        return actor, materials

    def _letter_builder(self, name: str) -> Callable[[Any, list[Any]], None]:
        def add(builder: Any, materials: list[Any]) -> None:
            add_letter_to_builder(
                builder, name, materials[0], self._letter_physx_material, self.letter_density
            )

        return add

    def _bowl_builder(self, builder: Any, material: list[Any]) -> None:
        """Base disc (material[1], drawn darker) and a ring wall of boxes (material[0])."""
        base_half = self.bowl_base_thickness / 2
        base_pose = sapien.Pose(p=[0.0, 0.0, base_half]) * X_TO_Z
        radius = self.bowl_outer_radius
        # The base collides as 8 crossed spokes (a 16-gon), not a cylinder: SAPIEN's cylinder is a
        # PhysX custom geometry, and letters landing on cylinders crashed the CPU simulator.
        spokes = 8
        spoke = [radius, radius * math.tan(math.pi / (2 * spokes)), base_half]
        for i in range(spokes):
            a = math.pi * i / spokes
            pose = sapien.Pose(p=[0.0, 0.0, base_half], q=[math.cos(a / 2), 0, 0, math.sin(a / 2)])
            builder.add_box_collision(pose=pose, half_size=spoke)
        builder.add_cylinder_visual(
            pose=base_pose, radius=radius, half_length=base_half, material=material[1]
        )
        n = self.bowl_wall_segments
        mid = self.bowl_inner_radius + self.bowl_wall_thickness / 2
        # Chord length that closes the ring at its outer edge.
        half_len = self.bowl_outer_radius * math.tan(math.pi / n)
        half = [self.bowl_wall_thickness / 2, half_len, self.bowl_wall_height / 2]
        for i in range(n):
            a = 2 * math.pi * i / n
            pose = sapien.Pose(
                p=[mid * math.cos(a), mid * math.sin(a), self.bowl_wall_height / 2],
                q=[math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)],
            )
            builder.add_box_collision(pose=pose, half_size=half)
            builder.add_box_visual(pose=pose, half_size=half, material=material[0])

    def _build_cup(self) -> Actor:
        """The suction cup: a short square prism whose origin is its tip (bottom centre), drawn
        as a cylinder, plus a visual shaft above it."""
        builder = self.scene.create_actor_builder()
        grey = sapien.render.RenderMaterial(base_color=[0.2, 0.2, 0.2, 1.0])
        pose = sapien.Pose(p=[0.0, 0.0, self.cup_length / 2]) * X_TO_Z
        half = self.cup_length / 2
        # A box, not a cylinder, collides: see _bowl_builder.
        box = [self.cup_radius, self.cup_radius, half]
        builder.add_box_collision(pose=sapien.Pose(p=[0.0, 0.0, half]), half_size=box)
        builder.add_cylinder_visual(
            pose=pose, radius=self.cup_radius, half_length=half, material=grey
        )
        shaft = sapien.Pose(p=[0.0, 0.0, self.cup_length + 0.05])
        builder.add_box_visual(pose=shaft, half_size=[0.004, 0.004, 0.05], material=grey)
        builder.set_initial_pose(sapien.Pose(p=list(self.cup_home)))
        cup: Actor = builder.build_kinematic(name="suction_cup")
        return cup

    def _index_bodies(self) -> None:
        """Entity names -> (env, letter) so that contact reports can be read without lookups."""
        self._letter_of_entity: dict[str, tuple[int, int]] = {}
        for k, actor in enumerate(self.letters):
            for i, entity in enumerate(sub_scene_entities(actor)):
                self._letter_of_entity[entity.name] = (i, k)
        self._cup_env_of_entity = {e.name: i for i, e in enumerate(sub_scene_entities(self.cup))}
