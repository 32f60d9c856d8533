# Scale on CPU: every request is CPU-bound work on the server's own pool.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: pargcn
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: pargcn}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
