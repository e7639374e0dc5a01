"""ddl-ros: what a pip install lacks from ros2cli, for a running node, with rclpy services only.

ros2cli (``ros2 param``, ``ros2 lifecycle``, ``ros2 topic``) comes with a system ROS; its tools
need rosidl_runtime_py, which has no pip wheel. These cover what a user of this node needs:

    ddl-ros param list NODE
    ddl-ros param get NODE NAME
    ddl-ros param set NODE NAME VALUE            # VALUE as YAML; an int is taken for a double
    ddl-ros param dump NODE [--output FILE]      # ros2 param dump's YAML: loads with --params-file
    ddl-ros lifecycle get NODE
    ddl-ros lifecycle set NODE TRANSITION        # configure, activate, deactivate, cleanup, shutdown
    ddl-ros diagnostics [--node NODE]            # the node's newest /diagnostics status

NODE is the node's name (``stereo_depth_node``) or its fully qualified name (``/cam/front_depth``).
Run it in the node's ROS environment (``ROS_DOMAIN_ID`` and the rest; ``make`` sets the project's).
"""
from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Iterable, Mapping
from typing import Any

import yaml

from ddl_core.cli import run_command
from ddl_ros.errors import DDLRosError

__all__ = ['dump_parameters', 'main', 'parse_value']

#: Lifecycle transitions by their ros2cli names.
TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')


def dump_parameters(node: str, values: Mapping[str, Any]) -> str:
    """``values`` (name -> Python value) as ``ros2 param dump`` writes them: under the node's fully
    qualified name and ``ros__parameters``, dotted names nested, keys sorted."""
    tree: dict[str, Any] = {}
    for name in sorted(values):
        *parents, leaf = name.split('.')
        branch = tree
        for part in parents:
            branch = branch.setdefault(part, {})
        branch[leaf] = values[name]
    name = node if node.startswith('/') else f'/{node}'
    return yaml.safe_dump({name: {'ros__parameters': tree}}, default_flow_style=False, sort_keys=True)


def parse_value(text: str, current: Any) -> Any:
    """``text`` (YAML, as ``ros2 param set`` reads it) as a value of ``current``'s type: a string
    parameter keeps the text as it is, a double takes an int."""
    if isinstance(current, str):
        return text
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise DDLRosError(f'{text!r} is not a YAML value: {error}') from error
    if isinstance(current, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(current, list) and current and isinstance(current[0], float) and isinstance(value, list):
        return [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


class _Client:
    """One rclpy node that calls a target node's services."""

    def __init__(self, node_name: str, *, timeout: float):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        self.timeout = timeout
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('ddl_ros_cli', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.target = self._resolve(node_name)

    def _resolve(self, name: str) -> str:
        """The fully qualified name of the one running node called ``name``."""
        deadline = time.monotonic() + self.timeout
        while True:
            found = [f'{ns.rstrip("/")}/{n}' for n, ns in self.node.get_node_names_and_namespaces()]
            wanted = [fq for fq in found if fq == name or (not name.startswith('/') and fq.rsplit('/', 1)[1] == name)]
            if len(wanted) == 1:
                return wanted[0]
            if len(wanted) > 1:
                raise DDLRosError(f'{len(wanted)} nodes are called {name}: {", ".join(sorted(wanted))}; '
                                  'give the fully qualified name')
            if time.monotonic() > deadline:
                raise DDLRosError(f'no node {name} on the graph (ROS_DOMAIN_ID and discovery as the node\'s?)')
            time.sleep(0.1)

    def call(self, kind: type, service: str, request: Any) -> Any:
        client = self.node.create_client(kind, f'{self.target}/{service}')
        try:
            if not client.wait_for_service(timeout_sec=self.timeout):
                raise DDLRosError(f'{self.target} offers no {service} service')
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
            if not future.done() or future.result() is None:
                raise DDLRosError(f'{self.target}/{service} did not answer in {self.timeout:g} s')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _parameter_names(client: _Client) -> list[str]:
    from rcl_interfaces.srv import ListParameters
    return sorted(client.call(ListParameters, 'list_parameters', ListParameters.Request()).result.names)


def _get(client: _Client, names: Iterable[str]) -> dict[str, Any]:
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    names = list(names)
    values = client.call(GetParameters, 'get_parameters', GetParameters.Request(names=names)).values
    unset = [name for name, value in zip(names, values, strict=True) if value.type == ParameterType.PARAMETER_NOT_SET]
    if unset:
        raise DDLRosError(f'{client.target} has no parameter {", ".join(unset)}')
    return {name: parameter_value_to_python(value) for name, value in zip(names, values, strict=True)}


def _param(args: argparse.Namespace, client: _Client) -> int:
    if args.action == 'list':
        print('\n'.join(_parameter_names(client)))
    elif args.action == 'get':
        print(yaml.safe_dump(_get(client, [args.name]), default_flow_style=False).strip())
    elif args.action == 'dump':
        text = dump_parameters(client.target, _get(client, _parameter_names(client)))
        if args.output:
            with open(args.output, 'w', encoding='utf-8') as handle:
                handle.write(text)
            print(f'wrote {args.output}')
        else:
            sys.stdout.write(text)
    else:
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        value = parse_value(args.value, _get(client, [args.name])[args.name])
        request = SetParameters.Request(parameters=[Parameter(args.name, value=value).to_parameter_msg()])
        result = client.call(SetParameters, 'set_parameters', request).results[0]
        if not result.successful:
            raise DDLRosError(f'{args.name} not set: {result.reason or "rejected"}')
        print(f'set {args.name} = {value!r}')
    return 0


def _lifecycle(args: argparse.Namespace, client: _Client) -> int:
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
    state = client.call(GetState, 'get_state', GetState.Request()).current_state
    if args.action == 'get':
        print(f'{state.label} [{state.id}]')
        return 0
    # Only what the state offers (as ros2 lifecycle does): rclpy answers no request for another
    # one, and a shutdown has one id per starting state.
    offered = client.call(GetAvailableTransitions, 'get_available_transitions',
                          GetAvailableTransitions.Request()).available_transitions
    matching = [t.transition for t in offered if t.transition.label == args.transition]
    if not matching:
        labels = sorted({t.transition.label for t in offered})
        raise DDLRosError(f'{args.transition} is not a transition from {state.label} '
                          f'(from there: {", ".join(labels) or "none"})')
    if not client.call(ChangeState, 'change_state', ChangeState.Request(transition=matching[0])).success:
        raise DDLRosError(f'{args.transition} failed on {client.target} (its log says why)')
    if args.transition == 'shutdown':      # finalized; a node's process may exit right after it
        print('shutdown: now finalized')
        return 0
    state = client.call(GetState, 'get_state', GetState.Request()).current_state
    print(f'{args.transition}: now {state.label}')
    return 0


def _diagnostics(args: argparse.Namespace) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    context = Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    try:
        node = rclpy.create_node('ddl_ros_cli', context=context)
        executor.add_node(node)
        found: list[Any] = []

        def receive(message: DiagnosticArray) -> None:
            for status in message.status:
                # diagnostic_updater's naming: "<node's fully qualified name>: <what>".
                source = status.name.split(': ', 1)[0]
                if args.node is None or args.node in (source, source.rsplit('/', 1)[-1]):
                    found.append(status)
        node.create_subscription(DiagnosticArray, '/diagnostics', receive, 10)
        deadline = time.monotonic() + args.timeout
        while not found and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if not found:
            raise DDLRosError(f'no /diagnostics status{f" from {args.node}" if args.node else ""} '
                              f'in {args.timeout:g} s')
        status = found[-1]
        level = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}.get(int.from_bytes(status.level, 'little')
                                                              if isinstance(status.level, bytes) else int(status.level))
        print(f'{status.name}: {level} {status.message}'.rstrip())
        for pair in status.values:
            print(f'  {pair.key}: {pair.value}')
        return 0
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='ddl-ros', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--timeout', type=float, default=10.0, help='seconds to wait for the node / an answer')
    verbs = parser.add_subparsers(dest='verb', required=True)
    param = verbs.add_parser('param', help="a node's parameters").add_subparsers(dest='action', required=True)
    param.add_parser('list').add_argument('node')
    get = param.add_parser('get')
    get.add_argument('node')
    get.add_argument('name')
    put = param.add_parser('set')
    put.add_argument('node')
    put.add_argument('name')
    put.add_argument('value')
    dump = param.add_parser('dump')
    dump.add_argument('node')
    dump.add_argument('--output', default=None)
    lifecycle = verbs.add_parser('lifecycle', help="a managed node's state").add_subparsers(dest='action',
                                                                                           required=True)
    lifecycle.add_parser('get').add_argument('node')
    change = lifecycle.add_parser('set')
    change.add_argument('node')
    change.add_argument('transition', choices=TRANSITIONS)
    diagnostics = verbs.add_parser('diagnostics', help="a node's newest /diagnostics status")
    diagnostics.add_argument('--node', default=None, help='its name or fully qualified name (default: any)')
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def body() -> int:
        if args.verb == 'diagnostics':
            return _diagnostics(args)
        client = _Client(args.node, timeout=args.timeout)
        try:
            return _param(args, client) if args.verb == 'param' else _lifecycle(args, client)
        finally:
            client.close()
    return run_command('ddl-ros', body, expected=(DDLRosError,))


if __name__ == '__main__':
    raise SystemExit(main())
