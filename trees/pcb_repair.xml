<?xml version="1.0" encoding="UTF-8"?>
<!-- Station pcb_repair (seed 000; docs/pcb-station.md). One board: wait for it on the fixture, then
     for every component its board file flags for removal: move the camera above the component's
     nominal place, centre it by visual servoing (its X/Y), measure the depth to the board with the
     two lasers (Z), desolder it and lift it off, drop it in the scrap bin, check with the camera
     that it is gone from the board, and commit its part record. A component that fails any step is recorded with
     the step's reason and left on the board; the station goes on with the next one.
     Resumable: the daemon ticks this tree again from its root after Hold/Unhold, Stop/Start and
     Suspend/Unsuspend. While a board's job is open (job_open) and the board is still on the
     fixture, the tree carries on with it: NextComponent outputs the component a halt cut short
     again, with resume_after saying where it goes on (skills/pcb/resume.py): after the drop, after
     the lift, or afresh (its cut-short record marked interrupted, a new one begun). -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="one board">
      <SetDigitalOutput name="lasers off" io="tool_io" signal="lasers" value="false"/>
      <SetDigitalOutput name="hot air off" io="tool_io" signal="hot_air" value="false"/>
      <Fallback name="a board to work on">
        <!-- The board whose job a halt interrupted, still on the fixture: go on with it. -->
        <Sequence name="the board begun">
          <ScriptCondition name="its job is open" code="job_open"/>
          <DigitalInputIs name="still on the fixture" io="robot" signal="di7" level="true"/>
        </Sequence>
        <!-- A fresh board: the last one taken away (DI-7 off), then, with the arm parked out of the
             operator's way, the next one put down (DI-7 on). -->
        <Sequence name="a fresh board">
          <WaitForDigitalInput name="wait until the fixture is empty" io="robot" signal="di7" level="false"/>
          <MoveTo name="park" pose="park"/>
          <WaitForDigitalInput name="wait for a board" io="robot" signal="di7" level="true"/>
          <Script name="from its first component" code="index := 0; job_open := true"/>
        </Sequence>
      </Fallback>
      <ForceSuccess name="the job is done when no component is left">
        <KeepRunningUntilFailure name="every component to remove">
          <Sequence name="next one">
            <NextComponent name="next component"/>
            <SubTree ID="RemoveComponent" name="remove it" _autoremap="true"/>
          </Sequence>
        </KeepRunningUntilFailure>
      </ForceSuccess>
      <MoveTo name="park again" pose="park"/>
      <Script name="the board is done" code="job_open := false"/>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="RemoveComponent">
    <Fallback name="remove, or record why not">
      <Sequence name="remove">
        <!-- Skipped for a component a halt cut short after it came off the board. -->
        <Sequence name="off the board" _skipIf="resume_after != ''">
          <MoveAbove name="camera above its nominal place" target="{target}" point="camera"
                     height_mm="{inspect_depth_mm}" surface_z="{nominal_z}"/>
          <IBVSAlign name="align over it" target="{target}" size="{size}" surface_z="{nominal_z}"
                     tracker="{tracker}" converged_px="{servo_converged_px}" max_step_px="{servo_max_step_px}"
                     max_iterations="{servo_max_iterations}" x="{x}" y="{y}" position="{position}"
                     iterations="{iterations}" align_time_s="{align_time_s}" iteration="{iteration}"
                     error_px="{error_px}" result="{aligned}"/>
          <RecordStep name="record where it is" step="aligned" located="{aligned}"/>
          <LaserDepth name="laser depth" nominal_z="{nominal_z}" surface_z="{surface_z}" depth_mm="{depth_mm}"
                      result="{measured}"/>
          <RecordStep name="record the depth" step="measured" measurement="{measured}"/>
          <Desolder name="desolder and lift" target="{position}" surface_z="{surface_z}" height_mm="{height_mm}"
                    profile="{profile}" lifted="{lifted}"/>
          <RecordStep name="record the lift" step="lifted" location="nozzle"/>
        </Sequence>
        <!-- Skipped for one a halt cut short after it was dropped in the bin. -->
        <Sequence name="into the scrap bin" _skipIf="resume_after == 'dropped'">
          <MoveTo name="over the scrap bin" pose="scrap"/>
          <PartOnNozzle name="still on the nozzle"/>
          <SetVacuum name="drop it" gripper="vacuum" on="false"/>
          <RecordStep name="record the drop" step="dropped" location="scrap"/>
        </Sequence>
        <MoveAbove name="camera above its place" target="{position}" point="camera"
                   height_mm="{inspect_depth_mm}" surface_z="{surface_z}"/>
        <VerifyRemoved name="is it gone" target="{position}" size="{size}" surface_z="{surface_z}"/>
        <RecordComponent name="removed" verdict="removed"/>
      </Sequence>
      <RecordComponent name="not removed" verdict="failed"/>
    </Fallback>
  </BehaviorTree>
</root>
