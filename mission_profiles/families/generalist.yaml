# The missions the generalist HGAM policy trains on: paper-2m1c's world and rules with teams of
# 1-4 MUAVs and 1-2 CUAVs, more or fewer PoIs and obstacles, a smaller or larger workspace, and
# events that may strike any mission. Each mission draws every range anew (hgam_fly/family.py).
name: generalist
description: paper-2m1c's world and rules, teams 1m1c-4m2c, PoIs, obstacles, workspace and events drawn per mission.
base: paper-2m1c
teams:
  muavs: [1, 4]
  cuavs: [1, 2]
pois:
  count: [60, 140]                 # paper-2m1c has 100
obstacles:
  cylinders: [1, 5]                # paper-2m1c has 3 of each
  boxes: [1, 5]
workspace:
  side: [14.0, 18.0]               # paper-2m1c is 16 x 16
events:
  new_pois: {probability: 0.3, step: [60, 350], count: [10, 40]}
  obstacle: {probability: 0.3, step: [60, 350], size: [0.6, 1.2]}
  uav_lost: {probability: 0.2, step: [100, 450], role: any}
  # a wind of up to 0.04 units per step (a third of a full step) with gusts, from a direction drawn per mission
  wind: {probability: 0.3, step: [1, 400], speed: [0.01, 0.04], gust: [0.0, 0.015], duration: [100, 400]}
  # the team link goes quiet for a while: mates are known where they were when it dropped
  link_dropout: {probability: 0.3, step: [50, 500], duration: [20, 120]}
