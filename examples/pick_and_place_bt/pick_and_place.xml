<?xml version="1.0" encoding="UTF-8"?>
<!-- The paper's pick-and-place cycle as a behaviour tree (BehaviorTree.CPP v4, as Groot2 writes it):
     pick the part from the middle tray (a grasp retried up to three times), step back to a wait pose while
     a human is near, place the part in the right tray, go home. The motions' targets are the scenario's
     [targets]; the wait pose differs between the variants. -->
<root BTCPP_format="4" main_tree_to_execute="PickAndPlace">
  <BehaviorTree ID="PickAndPlace">
    <Sequence name="cycle">
      <SubTree ID="Pick" name="pick" above="pick_above" at="pick"/>
      <Fallback name="wait_for_human">
        <Inverter name="no_human_near">
          <IsHumanNear/>
        </Inverter>
        <MoveL name="retreat" target="wait_pose"/>
      </Fallback>
      <Script code="goal := 'place_above'"/>
      <MoveL name="to_place" target="{goal}"/>
      <MoveL name="down" target="place"/>
      <OpenGripper/>
      <MoveL name="up" target="{goal}"/>
      <MoveL name="home" target="home"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Pick">
    <Sequence>
      <MoveL name="approach" target="{above}"/>
      <RetryUntilSuccessful num_attempts="3">
        <Sequence name="grasp">
          <MoveL name="down" target="{at}"/>
          <CloseGripper/>
        </Sequence>
      </RetryUntilSuccessful>
      <MoveL name="lift" target="{above}"/>
    </Sequence>
  </BehaviorTree>

  <TreeNodesModel>
    <SubTree ID="Pick">
      <input_port name="above"/>
      <input_port name="at"/>
    </SubTree>
    <Action ID="MoveL"><input_port name="target"/></Action>
    <Action ID="CloseGripper"/>
    <Action ID="OpenGripper"/>
    <Condition ID="IsHumanNear"/>
  </TreeNodesModel>
</root>
